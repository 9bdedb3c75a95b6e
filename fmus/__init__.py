"""The Modelica-to-FMU pipeline (rumoca front end, CasADi back end, shared C shell).

Data flow: :mod:`ip3d.fmus.frontend` (rumoca in a subprocess: Modelica to its flat IR) ->
:mod:`ip3d.fmus.rumoca_ir` (the IR read into :mod:`ip3d.fmus.flat`, refusing what is not handled) ->
:mod:`ip3d.fmus.symbolic` (CasADi: continuous part solved, discrete state and events) ->
:mod:`ip3d.fmus.codegen` and :mod:`ip3d.fmus.model_description` (C sources, XML) ->
:mod:`ip3d.fmus.build` (compile and pack into ``build/fmus/<Name>.fmu``).
"""
