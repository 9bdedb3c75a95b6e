"""The design stage: the Rig linearized, LQR, observer and MRAC designed (paper sections
4-6), written as Modelica (``Controllers/Design.mo``) and reported (docs/reproduction.md)."""
