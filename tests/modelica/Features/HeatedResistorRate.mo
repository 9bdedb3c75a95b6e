within Features;
model HeatedResistorRate "the rate of change der(i) of a resistor's current (an algebraic variable under der(): index reduction) through a resistance computed from parameters, R_actual = R*(1 + alpha*(T - T_ref)) (MSL's resistors and conductors): a coefficient of the differentiated v = R_actual*i that is constant in time; the charge through it is a state"
  parameter Real R = 2 "resistance at T_ref";
  parameter Real alpha = 0.01 "temperature coefficient";
  parameter Real T = 350 "temperature";
  parameter Real T_ref = 300 "reference temperature";
  parameter Real A = 3 "amplitude of the source";
  parameter Real w = 2 "angular frequency of the source";
  Real T_heatPort "the resistor's temperature";
  Real R_actual "the resistance at T_heatPort";
  Real v "the source's voltage";
  Real i "the current";
  Real di "der(i)";
  Real q(start = 0.5, fixed = true) "the charge through the resistor";
equation
  T_heatPort = T;
  R_actual = R*(1 + alpha*(T_heatPort - T_ref));
  v = A*sin(w*time);
  v = R_actual*i;
  di = der(i);
  der(q) = i;
end HeatedResistorRate;
