within Features;
model Staircase "an Integer counter stepped by time events"
  parameter Real period = 0.25;
  output Integer count(start = 0);
  output Real y;
equation
  when sample(0, period) then
    count = pre(count) + 1;
  end when;
  y = 0.5*count;
  annotation(experiment(StopTime = 1));
end Staircase;
