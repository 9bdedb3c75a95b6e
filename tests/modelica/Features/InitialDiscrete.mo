within Features;
model InitialDiscrete "Initial equations of when-assigned discrete variables, their values from parameters"
  parameter Real startTime(unit = "s") = 0.2 "First sample";
  parameter Real period(unit = "s") = 0.5 "Sample period";
  discrete Real pulseStart(unit = "s") "Start of the current period (the first one before it starts)";
  discrete Real held "Counts the samples from 2 startTime";
  Real x(start = 0, fixed = true) "Integral of held";
initial equation
  pulseStart = startTime;
  pre(held) = 2*startTime;
equation
  when sample(startTime, period) then
    pulseStart = time;
    held = pre(held) + 1;
  end when;
  der(x) = held;
  annotation (experiment(StopTime = 1.0));
end InitialDiscrete;
