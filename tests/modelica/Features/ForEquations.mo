within Features;
model ForEquations "for-equations over arrays with der() (rumoca's own expansion loses der(x[i]) for i >= 3)"
  constant Integer n = 4;
  Real x[n](each start = 1, each fixed = true);
  Real A[2, 3](each start = 1, each fixed = true);
  Real y[n];
equation
  for i in 1:n loop
    y[i] = 0.5*i*x[i];
    der(x[i]) = -y[i];
  end for;
  for i in 1:2 loop
    for j in 1:3 loop
      der(A[i, j]) = -(i + 0.1*j)*A[i, j];
    end for;
  end for;
  annotation(experiment(StopTime = 1));
end ForEquations;
