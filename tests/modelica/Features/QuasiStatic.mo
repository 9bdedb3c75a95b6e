within Features;
model QuasiStatic "a final quasiStatic = true: its coil's current is algebraic, not a state (the branch with der() is not taken)"
  parameter Real R(unit = "Ohm") = 2 "series resistance";
  parameter Real V(unit = "V") = 1 "source voltage";
  QuasiStaticCoil coil(final quasiStatic = true);
  QuasiStaticCoil free(L = 0.25) "transients kept: its current is a state";
  Real E(unit = "J", start = 0, fixed = true) "energy dissipated in R by the coil's current";
  output Real i(unit = "A") "current through the quasi-static coil";
  output Real j(unit = "A") "current through the free coil";
initial equation
  free.i = 0;
equation
  V = R*coil.i + coil.v;
  V = R*free.i + free.v;
  der(E) = R*coil.i^2;
  i = coil.i;
  j = free.i;
  annotation(experiment(StopTime = 1));
end QuasiStatic;
