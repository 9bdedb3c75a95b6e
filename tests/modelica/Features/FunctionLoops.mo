within Features;
model FunctionLoops "for loops in functions, element assignments, a call of several outputs as a statement"
  function split "Two multiples of a number"
    input Real a "The number";
    output Real p "Twice it";
    output Real q "Three times it";
  algorithm
    p := 2*a;
    q := 3*a;
  end split;
  function affine "q - p c[i] for each element, p and q from the first"
    input Real c[:] "Coefficients";
    output Real r[size(c, 1)] "The results";
  protected
    Real p "Twice c[1]";
    Real q "Three times c[1]";
  algorithm
    (p, q) := split(c[1]);
    for i in 1:size(c, 1) loop
      r[i] := -c[i]*p + q;
    end for;
  end affine;
  function anyTrue "Whether one of the values is true"
    input Boolean b[:] "Values";
    output Boolean result "One is true";
  algorithm
    result := false;
    for i in 1:size(b, 1) loop
      result := result or b[i];
    end for;
  end anyTrue;
  parameter Real c[3] = {1, 2, 3} "Coefficients";
  parameter Real r[3] = affine(c) "{1, -1, -3} at the defaults";
  Real x(start = 1, fixed = true) "Grows at the rate r[1]";
  output Boolean late = anyTrue({time > 0.5, time > 0.7}) "After 0.5 s";
equation
  der(x) = r[1]*x;
  annotation (experiment(StopTime = 1));
end FunctionLoops;
