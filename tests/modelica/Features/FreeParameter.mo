within Features;
model FreeParameter "a gain found by the initialization: the output starts at its target"
  parameter Real target = 2 "what y must be at the start";
  parameter Real k(fixed = false, start = 1) "gain, from the initial equation";
  parameter Real k2 = 2*k "a parameter calculated from it";
  Real x(start = 0.5, fixed = true);
  output Real y;
initial equation
  y = target;
equation
  der(x) = -x;
  y = k*x + k2*x^2;
  annotation(experiment(StopTime = 1));
end FreeParameter;
