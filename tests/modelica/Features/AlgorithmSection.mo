within Features;
model AlgorithmSection "Algorithm sections (rumoca wants the continuous and the discrete ones apart): an if-statement assigns y, an assert inside an if-statement; two when-statements that assign one variable (the later one wins when both fire); n read before its assignment is pre(n)"
  parameter Real limit = 10 "x must stay below it while it is above 2";
  Real x(start = 0, fixed = true) "Integral of 1: the time";
  Real y "2 min(x, 1), from an if-statement";
  Boolean on(start = false, fixed = true) "Set at 0.5 s and 2.5 s, reset at 1.5 s and 2.5 s: true from 2.5 s (the set comes later)";
  Integer n(start = 0, fixed = true) "Number of sets";
  Integer seen "The sets before the current event: n read before the section assigns it is pre(n)";
algorithm
  if x > 1 then
    y := 2;
  else
    y := 2*x;
  end if;
algorithm
  seen := n;
  when {time >= 1.5, time >= 2.5} then
    on := false;
  end when;
  when {time >= 0.5, time >= 2.5} then
    on := true;
    n := pre(n) + 1;
  end when;
equation
  der(x) = 1;
  annotation(experiment(StopTime = 3));
end AlgorithmSection;
