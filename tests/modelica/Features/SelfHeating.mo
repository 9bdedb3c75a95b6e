within Features;
model SelfHeating "a resistor heated by its own loss on a sine source: an algebraic loop whose resistance has no start value"
  parameter Real R0(unit = "Ohm") = 100 "resistance at T0";
  parameter Real alpha(unit = "1/K") = 1e-3 "temperature coefficient";
  parameter Real G(unit = "W/K") = 50 "thermal conductance to the ambient at T0";
  parameter Real T0(unit = "K") = 293.15 "ambient temperature";
  parameter Real V(unit = "V") = 220 "amplitude";
  constant Real pi = 3.141592653589793;
  Real v(unit = "V") "source voltage";
  Real i(unit = "A", start = 0) "current";
  Real R(unit = "Ohm") "actual resistance (no start value: 0 as a guess)";
  output Real P(unit = "W") "loss power";
  Real T(unit = "K", start = 288.15) "resistor temperature";
equation
  v = V*sin(2*pi*time);
  R = R0*(1 + alpha*(T - T0));
  v = R*i;
  P = v*i;
  P = G*(T - T0);
  annotation(experiment(StopTime = 1));
end SelfHeating;
