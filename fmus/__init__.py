"""The Modelica-to-FMU pipeline (rumoca front end, CasADi back end, shared C shell).

Data flow: :mod:`fmus.frontend` (rumoca in a subprocess: Modelica to its flat IR) ->
:mod:`fmus.rumoca_ir` (the IR read into :mod:`fmus.flat`, refusing what is not handled) ->
:mod:`fmus.symbolic` (CasADi: continuous part solved, discrete state and events) ->
:mod:`fmus.codegen` and :mod:`fmus.model_description` (C sources, XML) ->
:mod:`fmus.build` (compile and pack into ``build/fmus/<Name>.fmu``).
"""
