within Features;
model ComputedStarts "Starts computed from parameters: a fixed = false parameter's (Newton's first guess, MSL's SaturatingInductor Ipar(start = Inom/10)) and a fixed = true one of a variable that is not a state (MSL's DC machines: wMechanical(start = wNominal))"
  parameter Real target = 9 "What a^2 must be";
  parameter Real a(start = target/2, fixed = false) "From the initial equation: 3 (the guess picks the positive root)";
  parameter Real w0 = 2 "The start of w";
  Real x(start = 0) "A state without fixed = true: set by w's start";
  Real w(start = w0, fixed = true) "Not a state: 2 x, its start the initial equation";
initial equation
  a^2 = target;
equation
  w = 2*x;
  der(x) = -a*x;
  annotation (experiment(StopTime = 1));
end ComputedStarts;
