within Features;
model SmallScale "An oscillation of micrometres: its states carry their scale as the nominal attribute"
  parameter Real scale(unit = "m") = 1e-6 "Amplitude of the oscillation";
  parameter Real omega(unit = "rad/s") = 10 "Angular frequency of the oscillation";
  Real x(unit = "m", start = scale, fixed = true, nominal = scale) "Position";
  Real v(unit = "m/s", start = 0, fixed = true, nominal = omega*scale) "Velocity";
equation
  der(x) = v;
  der(v) = -omega^2*x;
  annotation (experiment(StopTime = 2, Tolerance = 1e-6));
end SmallScale;
