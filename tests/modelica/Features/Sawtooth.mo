within Features;
model Sawtooth "integer(), mod() and rem() of a continuous ramp: held between the events they generate"
  Real x(start = -1.05, fixed = true) "a ramp from -1.05 at 0.9 per second";
  output Real whole "integer(x)";
  output Real wrapped "mod(x, 0.5)";
  output Real remainder "rem(x, 0.5)";
  output Real quotient "div(x, 0.5)";
equation
  der(x) = 0.9;
  whole = integer(x);
  wrapped = mod(x, 0.5);
  remainder = rem(x, 0.5);
  quotient = div(x, 0.5);
  annotation(experiment(StopTime = 2.5));
end Sawtooth;
