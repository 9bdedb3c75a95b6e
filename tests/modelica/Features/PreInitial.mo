within Features;
model PreInitial "pre() of a discrete variable in an initial equation: its value at the initialization"
  Integer n;
  Real x(start = 0, fixed = true);
initial equation
  pre(n) = 2;
equation
  der(x) = 1;
  when x > 1 then
    n = pre(n) + 1;
  end when;
  annotation(experiment(StopTime = 2));
end PreInitial;
