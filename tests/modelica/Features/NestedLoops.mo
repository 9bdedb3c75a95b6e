within Features;
model NestedLoops "two nonlinear algebraic loops in a chain: the second reads the first one's solution"
  Real x1(start = 1, fixed = true);
  Real x2(start = 0.2) "its start is solved from the initial equation";
  Real y(start = 0.5) "first loop: y, z of x1, x2";
  Real z(start = 0);
  Real v(start = 0.5) "second loop: v, w of y, z and time";
  Real w(start = 0);
  Boolean low(start = true) "a relation of the second loop's unknown";
initial equation
  v = 0.6;
equation
  y^3 + y + z = x1;
  z^3 + z - y = x2;
  v^3 + v + w = y + 0.5*time;
  w^3 + w - v = z;
  der(x1) = w - x1;
  der(x2) = -v;
  low = v < 0.8;
  annotation(experiment(StopTime = 2));
end NestedLoops;
