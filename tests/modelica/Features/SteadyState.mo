within Features;
model SteadyState "a tank that starts in equilibrium with its inflow: der(h) = 0 as the initial equation"
  parameter Real q_in = 0.3 "inflow";
  parameter Real k = 0.5 "outflow coefficient";
  Real h(start = 1) "level (its start is only Newton's first guess)";
  Real v(start = 0.2, fixed = true) "a second state with a fixed start";
  output Real q_out;
initial equation
  der(h) = 0;
equation
  q_out = k*sqrt(h);
  der(h) = q_in - q_out;
  der(v) = -v;
  annotation(experiment(StopTime = 1));
end SteadyState;
