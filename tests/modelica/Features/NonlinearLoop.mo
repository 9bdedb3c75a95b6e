within Features;
model NonlinearLoop "an algebraic loop y^3 + y = x solved by Newton in the FMU"
  Real x(start = 2, fixed = true);
  Real y(start = 1);
  output Real z;
equation
  der(x) = -x;
  y^3 + y = x;
  z = 2*y;
  annotation(experiment(StopTime = 1));
end NonlinearLoop;
