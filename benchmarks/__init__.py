"""Benchmarks of the ip3d FMUs: build time and the cost of FMI calls.

``python -m benchmarks`` (``make bench``) prints, in one run of about a minute:

1. the forced build time of every FMU of ``modelica/fmus.toml`` (into a temporary
   directory: ``build/fmus`` is left alone);
2. the cost of one ``fmi2DoStep`` of the Rig at a 1 ms communication step, called from
   Python through FMPy and from C (``benchmarks/c/dostep_bench.c``, compiled at run time),
   with the adaptive integrator and with fixed-step RK4;
3. the cost of one Model Exchange derivative evaluation
   (``fmi2SetContinuousStates`` + ``fmi2GetDerivatives``), from Python and from C;
4. the real-time factor of the Rig at 1 ms steps;
5. the co-simulation master (``ip3d.cosim.master``): the real-time factor of the default
   scenarios, its own cost per macro step against a plain loop of the same FMPy calls, and
   its speed against FMPy's SSP master (``fmpy.ssp.simulate_ssp``) on ``LQRLoop.ssp``;
6. the vision pipeline (``ip3d.cosim.vision``): sphere detection at 800x600 in tracking and
   full-search mode against the camera's 123 frames/s, rendering a frame, calibration, and
   the LQR scenario with the vision sensor against the ideal sampled one, and the same
   figures with the renderer and detector from before issue 12, side by side.

The figures are measurements only; nothing here passes or fails on timing.
"""
