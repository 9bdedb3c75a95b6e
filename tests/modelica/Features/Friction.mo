within Features;
model Friction "a mass with viscous and Coulomb friction"
  parameter Real m = 1;
  parameter Real F = 0.5;
  parameter Real c = 0.1;
  parameter Real k = 1;
  Real x(start = 1, fixed = true);
  Real v(start = -0.2, fixed = true) "sliding at the start (see docs/fmus.md: an indicator exactly 0 at t0)";
  Real f;
equation
  der(x) = v;
  m*der(v) = -k*x - c*v - f;
  if v > 0 then
    f = F;
  elseif v < 0 then
    f = -F;
  else
    f = 0;
  end if;
  annotation(experiment(StopTime = 5));
end Friction;
