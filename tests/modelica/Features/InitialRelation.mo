within Features;
model InitialRelation "A steady-state start through a relation: the source's time < startTime holds at the initialization"
  parameter Real startTime(unit = "s") = 0.2 "When the source steps down";
  parameter Real T(unit = "s") = 0.3 "Time constant of the filter";
  Real u = if time < startTime then 1 else 0.4 "The source: 1, then 0.4";
  Real x(start = 0) "The filter's output, steady at the start";
initial equation
  der(x) = 0;
equation
  der(x) = (u - x)/T;
  annotation (experiment(StopTime = 1));
end InitialRelation;
