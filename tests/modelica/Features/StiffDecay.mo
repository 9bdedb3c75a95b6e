within Features;
model StiffDecay "A fast mode (1 us) beside a slow one (1 s): stiff; a state event and a time event on the way"
  parameter Real a(unit = "1/s") = 1e6 "Rate of the fast mode";
  parameter Real t1(unit = "s") = 2 "Time of the time event";
  Real x(start = 1, fixed = true) "Fast state: follows sin(time) after a few microseconds";
  Real y(start = 0, fixed = true) "Slow state: the integral of x";
  Real w(start = 0, fixed = true) "A ramp from t1 on";
  discrete Real t_cross(start = -1, fixed = true) "When x rose past 0.5";
equation
  der(x) = -a*(x - sin(time)) + cos(time);
  der(y) = x;
  der(w) = if time >= t1 then 1 else 0;
  when x > 0.5 then
    t_cross = time;
  end when;
  annotation (experiment(StopTime = 3, Tolerance = 1e-6));
end StiffDecay;
