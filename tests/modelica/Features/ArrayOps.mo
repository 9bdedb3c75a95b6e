within Features;
model ArrayOps "array operators that must keep their Modelica meaning"
  constant Integer n = 2 "size of the arrays";
  parameter Real A[n, n] = [1, 2; 3, 4];
  parameter Real a[n] = {1, 2};
  Real x[n](each start = 1, each fixed = true);
  output Real elementwise[n] "a .* x";
  output Real squared[n] "A^2 * x";
  output Real unit[n] "A^0 * x";
  output Real row[n] "x * A (x as a row)";
  output Real scaled[3] "i * x[1] for i in 1:3";
  output Real divided[n] "x ./ a";
equation
  der(x) = -x;
  elementwise = a .* x;
  squared = A^2 * x;
  unit = A^0 * x;
  row = x * A;
  for i in 1:3 loop
    scaled[i] = i*x[1];
  end for;
  divided = x ./ a;
end ArrayOps;
