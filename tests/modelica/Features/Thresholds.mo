within Features;
model Thresholds "thresholds that differ past the 6th significant digit switch at their own times"
  Real x(start = 99998, fixed = true);
  Real y(start = 0, fixed = true);
  discrete Real ta(start = -1), tb(start = -1), tc(start = -1), td(start = -1), te(start = -1);
equation
  der(x) = 1;
  der(y) = 1;
  when x >= 100000 then
    ta = time;
  end when;
  when x >= 100000.4 then
    tb = time;
  end when;
  when y >= 0.505 then
    tc = time;
  end when;
  when y >= 0.5050001 then
    td = time;
  end when;
  when y >= 0.505 then
    te = time;
  end when;
  annotation(experiment(StopTime = 3));
end Thresholds;
