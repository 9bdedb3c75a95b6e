within Features;
model SampledP "a first-order plant under a sampled proportional controller"
  parameter Real k = 2;
  parameter Real Ts = 0.1;
  Real x(start = 1, fixed = true);
  discrete Real u(start = 0);
equation
  der(x) = -x + u;
  when sample(0, Ts) then
    u = -k*x;
  end when;
  annotation(experiment(StopTime = 1));
end SampledP;
