within Features;
model Discrete "Integer, Boolean and enumeration variables, parameters and inputs; edge, change, elsewhen, initial(), functions"
  function split "quotient and remainder of a by b, and which is larger"
    input Real a;
    input Real b;
    output Real quotient;
    output Real remainder;
    output Real larger;
  algorithm
    quotient := div(a, b);
    remainder := rem(a, b);
    if a > b then
      larger := a;
    else
      larger := b;
    end if;
  end split;
  parameter Integer steps(min = 1, max = 10) = 3 "ticks per gear change";
  parameter Boolean enabled = true "count at all";
  input Boolean hold(start = false) "while true the counter holds";
  input Integer offset(start = 0) "added to the output count";
  Real x(start = 0, fixed = true) "time, integrated";
  discrete Integer ticks(start = 0) "ticks of the 0.1 s clock";
  output Integer count "ticks plus offset";
  output Gear gear(start = Gear.park) "advances every steps ticks";
  output Boolean crossed(start = false) "x has passed 0.55";
  output Integer rises(start = 0) "rising edges of crossed";
  output Integer changes(start = 0) "changes of gear";
  output Integer started(start = 0) "set by when initial()";
  output Real q "div(ticks, steps)";
  output Real r "rem(ticks, steps)";
  output Real big "max(ticks, steps) through the function";
  output Real m "mod(-ticks, steps)";
equation
  der(x) = 1;
  when sample(0.1, 0.1) then
    ticks = if enabled and not hold then pre(ticks) + 1 else pre(ticks);
  end when;
  count = ticks + offset;
  when change(ticks) then
    gear = if mod(ticks, steps) == 0 then (if pre(gear) == Gear.park then Gear.slow else Gear.fast) else pre(gear);
  end when;
  crossed = x > 0.55;
  when edge(crossed) then
    rises = pre(rises) + 1;
  end when;
  when change(gear) then
    changes = pre(changes) + 1;
  elsewhen x > 0.95 then
    changes = pre(changes) + 100;
  end when;
  when initial() then
    started = 7;
  end when;
  (q, r, big) = split(ticks, steps);
  m = mod(-ticks, steps);
  annotation(experiment(StopTime = 1));
end Discrete;
