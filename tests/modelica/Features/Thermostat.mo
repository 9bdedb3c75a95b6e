within Features;
model Thermostat "a thermostat (when/elsewhen at thresholds an importer lands on exactly) and a time step"
  Real T(start = 20, fixed = true) "room temperature";
  Boolean heating(start = true);
  discrete Real t_off(start = -1) "last switch-off";
  discrete Real t_on(start = -1) "last switch-on";
  output Real setback "1 from t = 6.5 on (a time event, not an indicator)";
  Real y[2](each start = 0, each fixed = true) "the two thresholds of one when";
  output Integer both(start = 0) "when {y[1] > 1, y[2] > 1} fires on each";
equation
  der(T) = if heating then 2 else -1;
  when T > 22 then
    heating = false;
    t_off = time;
    t_on = pre(t_on);
  elsewhen T < 18 then
    heating = true;
    t_off = pre(t_off);
    t_on = time;
  end when;
  setback = if time > 6.5 then 1 else 0;
  der(y[1]) = 1;
  der(y[2]) = 0.5;
  when {y[1] > 1, y[2] > 1} then
    both = pre(both) + 1;
  end when;
  annotation(experiment(StopTime = 12));
end Thermostat;
