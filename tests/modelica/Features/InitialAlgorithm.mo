within Features;
model InitialAlgorithm "A pulse as MSL's Blocks.Sources.Pulse writes it: the period counter and the start of the current period set by an initial algorithm"
  parameter Real amplitude = 2 "Amplitude of the pulse";
  parameter Real width = 40 "Width of the pulse [% of the period]";
  parameter Real period(min = 1e-6) = 0.5 "Time for one period [s]";
  parameter Real startTime = -0.35 "Start of the first period [s]: before the start time of a run";
  Real y "The pulse";
  Real x(start = 0, fixed = true) "Its integral";
protected
  parameter Real T_width = period*min(width/100, 1) "Width of the pulse [s]";
  discrete Real T_start "Start time of the current period";
  discrete Integer count "Period count";
initial algorithm
  count := integer((time - startTime)/period);
  T_start := startTime + count*period;
equation
  when integer((time - startTime)/period) > pre(count) then
    count = pre(count) + 1;
    T_start = time;
  end when;
  y = if time < startTime then 0 else if time < T_start + T_width then amplitude else 0;
  der(x) = y;
  annotation(experiment(StopTime = 2));
end InitialAlgorithm;
