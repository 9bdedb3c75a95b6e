within Features;
model Comprehension "Array comprehensions {e for i in a:b} (sizes and steps known at build time), and a function called in an initial algorithm for its asserts (MSL's BooleanTable checks its table so)"
  function increasing "Asserts that a vector increases"
    input Real v[:];
  algorithm
    for i in 2:size(v, 1) loop
      assert(v[i] > v[i - 1], "the time points must increase");
    end for;
  end increasing;
  parameter Integer n = 4 "Number of rates";
  parameter Real w[n] = {i^2 for i in 1:n} "Rates 1, 4, 9, 16";
  parameter Real parity[n] = {mod(i + 1, 2.0) for i in 1:n} "0, 1, 0, 1 (as MSL's BooleanTable)";
  parameter Real down[3] = {2*k for k in 5:-2:1} "10, 6, 2: a range with a negative step";
  parameter Real times[3] = {0, 1, 2} "Checked by increasing() at the initialization";
  Real x[n](each start = 0, each fixed = true) "Integrals of the rates";
  Real z(start = 0, fixed = true) "Integral of sum(parity) + sum(down) = 20";
initial algorithm
  increasing(times);
equation
  der(x) = w;
  der(z) = sum(parity) + sum(down);
  annotation(experiment(StopTime = 1));
end Comprehension;
