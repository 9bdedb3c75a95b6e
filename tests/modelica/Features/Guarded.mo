within Features;
model Guarded "a draining tank whose level must stay positive, with a warning below 0.5"
  parameter Real k = 1 "drain rate";
  Real h(start = 1, fixed = true) "level";
equation
  der(h) = -k;
  assert(h > 0, "the tank ran dry");
  assert(h > 0.5, "the level is low", AssertionLevel.warning);
  annotation(experiment(StopTime = 2));
end Guarded;
