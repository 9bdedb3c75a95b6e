"""The Modelica-to-FMU pipeline (rumoca front end, CasADi back end, shared C shell).

Data flow: :mod:`fmus.frontend` (Modelica to flat Base Modelica text) ->
:mod:`fmus.basemodelica` (parse) -> :mod:`fmus.symbolic` (explicit ODE in CasADi) ->
:mod:`fmus.codegen` and :mod:`fmus.model_description` (C sources, XML) ->
:mod:`fmus.build` (compile and pack into ``build/fmus/<Name>.fmu``).
"""
