within Features;
model InitialPreValues "Initial equations that determine pre() of discrete variables through the model's equations (MSL's OnOffController and StateGraph steps)"
  parameter Boolean startOn = true "pre(on) at the initialization";
  Boolean on "Hysteresis: on below 0.4, off above 0.6, pre(on) between";
  Boolean active "A step, active at the start until t = 0.35";
  Boolean localActive;
  Boolean newActive;
  Real x(start = 0.5, fixed = true) "Rises while on, falls while off";
  Real y(start = 0, fixed = true) "Time the step was active";
initial equation
  pre(on) = startOn;
  active = true;
  pre(newActive) = pre(localActive);
equation
  on = pre(on) and x < 0.6 or x < 0.4;
  der(x) = if on then 1 else -1;
  localActive = pre(newActive);
  active = localActive;
  newActive = localActive and not time > 0.35;
  der(y) = if active then 1 else 0;
  annotation(experiment(StopTime = 1));
end InitialPreValues;
