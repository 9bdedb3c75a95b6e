within Features;
model IntegerInContinuous "Integer variables (from integer(), an if-expression, a when) in continuous equations"
  Real x(start = 0, fixed = true);
  Real z(start = 0, fixed = true) "integral of integer(x)";
  Real w(start = 0, fixed = true) "integral of the if-expression";
  Real v(start = 0, fixed = true) "integral of the when-assigned mode";
  Integer i "integer(x)";
  Integer j "2 above x = 1, else 0";
  Integer mode(start = 0);
equation
  der(x) = 1;
  i = integer(x);
  j = if x > 1 then 2 else 0;
  when x > 1.5 then
    mode = 3;
  end when;
  der(z) = i;
  der(w) = j;
  der(v) = mode;
  annotation(experiment(StopTime = 2.5));
end IntegerInContinuous;
