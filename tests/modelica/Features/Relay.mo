within Features;
model Relay "a relay with hysteresis heating a first-order plant"
  parameter Real low = 0.4;
  parameter Real high = 0.6;
  Real T(start = 0, fixed = true);
  output Boolean on(start = true);
equation
  der(T) = if on then 1 - T else -T;
  on = T < high and pre(on) or T < low;
  annotation(experiment(StopTime = 5));
end Relay;
