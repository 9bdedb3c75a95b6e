within Features;
model CalculatedSwitches "Non-Real parameters calculated from others (MSL's with_I = controllerType == PI or ...) are evaluated at build time, and what they are computed from is fixed with them"
  parameter Gear gear = Gear.fast "The selector";
  parameter Integer order = 2 "A count";
  parameter Real rate = 3.5 "A Real parameter that steps is computed from";
  parameter Real k = 1 "A parameter like any other";
  parameter Boolean moving = gear == Gear.slow or gear == Gear.fast "Calculated from the selector";
  parameter Integer steps = integer(rate) + max({order, 1}) "Calculated from a Real and an Integer: 5";
  final parameter Integer nx = if moving then 2*order else order "A calculated size: 4";
  parameter Real x_start[nx] = 2*ones(nx) "Starts of y, sized by nx";
  Real x(start = 1, fixed = true) "Decays at steps when moving";
  Real y[nx](start = x_start, each fixed = true) "Decay at k";
equation
  der(x) = if moving then -steps*x else 0;
  der(y) = -k*y;
  annotation (experiment(StopTime = 1));
end CalculatedSwitches;
