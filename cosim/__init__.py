"""Co-simulation: stepping the FMUs, scenarios, results and plots.

For now it runs the open-loop fall of the rod from the Rig FMU; the co-simulation master
with the controllers and the vision block builds on it.
"""
