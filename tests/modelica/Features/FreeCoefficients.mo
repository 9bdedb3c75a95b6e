within Features;
model FreeCoefficients "fixed = false parameters that initial equations give explicitly from parameters (MSL's filters: cr = CriticalDamping(order, normalized), (r, a, b, ku) = lowPass(...)) are calculated parameters: the steady state of a state whose rate is one of them starts"
  function split "Two values of a number"
    input Real a "The number";
    output Real p "Twice it";
    output Real q "It plus one";
    output Real none[0] "Nothing (MSL's c0[0] of a filter with real poles only)";
  algorithm
    p := 2*a;
    q := a + 1;
    none := zeros(0);
  end split;
  parameter Real w = 1.5 "A parameter";
  parameter Real r(fixed = false) "The rate: 2 w";
  parameter Real p(fixed = false) "Twice r";
  parameter Real q(fixed = false) "r + 1";
  parameter Real e[0](each fixed = false) "No unknowns";
  Real x "In steady state at the start: 1";
  Real z(start = 1, fixed = true) "Decays at p";
  output Real y "q";
initial equation
  (p, q, e) = split(r);
  r = 2*w;
  der(x) = 0;
equation
  der(x) = r*(1 + time - x);
  der(z) = -p*z;
  y = q;
  annotation (experiment(StopTime = 1));
end FreeCoefficients;
