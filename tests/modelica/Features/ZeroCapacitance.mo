within Features;
model ZeroCapacitance "a junction capacitance that an evaluated parameter makes 0 (MSL's semiconductors with CapVal = 0, Evaluate = true): c = C0*(1 + v^2) is 0, so c*der(v) vanishes and v is no state but an algebraic variable (the voltage of a resistor fed by a sine current); a first-order lag of v is the state"
  parameter Real C0 = 0 "zero-bias capacitance" annotation(Evaluate = true);
  parameter Real R = 2 "resistance parallel to the capacitance";
  parameter Real A = 1.5 "amplitude of the current";
  parameter Real w = 3 "angular frequency of the current";
  Real v(start = 0) "voltage across the junction";
  Real c "the junction capacitance at v";
  Real i "the current into the junction";
  Real x(start = 1, fixed = true) "a first-order lag of v";
equation
  c = C0*(1 + v^2);
  i = c*der(v) + v/R;
  i = A*sin(w*time);
  der(x) = v - x;
end ZeroCapacitance;
