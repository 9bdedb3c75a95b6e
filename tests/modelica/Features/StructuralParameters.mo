within Features;
model StructuralParameters "Parameters that shape the model (a size, a conditional component) are constants of the FMU"
  parameter Real width = 2.0 "Sets the size n";
  parameter Integer n = integer(width) + 1 "Size of x: evaluated at build time";
  parameter Real side = 1.0 "Sets the size m";
  parameter Integer m = integer(side^2) + 1 "Size of v: a power, which fmus/final_parameters.py leaves to the back end (a constant in the interface)";
  parameter Boolean extra = true "Whether z exists";
  parameter Real k = 1 "Decay rate: a parameter like any other";
  block Scale "A gain"
    parameter Real k = 1 "Gain";
    input Real u "Input";
    output Real y = k*u "Output";
  end Scale;
  parameter Real gain = 2 "The final gain of scale";
  Scale scale(final k = gain, u = 1) "Its gain final, bound to a parameter like any other";
  output Real scaled = scale.y "The gain";
  Real x[n](each start = 1, each fixed = true) "Decaying at k";
  Real z(start = 1, fixed = true) if extra "Decaying at 1";
  Real v[m](each start = 1, each fixed = true) "Decaying at 1";
equation
  der(x) = -k*x;
  der(v) = -v;
  if extra then
    der(z) = -z;
  end if;
  annotation (experiment(StopTime = 1));
end StructuralParameters;
