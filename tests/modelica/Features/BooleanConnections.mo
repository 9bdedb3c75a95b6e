within Features;
model BooleanConnections "Boolean and Integer blocks joined by connect(): the defining side on either side of each connection"
  connector BooleanOutput = output Boolean "A Boolean signal out of a block";
  connector BooleanInput = input Boolean "A Boolean signal into a block";
  connector IntegerOutput = output Integer "An Integer signal out of a block";
  connector IntegerInput = input Integer "An Integer signal into a block";
  block Pulse "True for the first half of each period"
    parameter Real period(unit = "s") = 0.5 "Period of the pulse";
    BooleanOutput y "The pulse";
    IntegerOutput count "Periods started";
    discrete Real started(unit = "s", start = 0, fixed = true) "Start of the current period";
  equation
    when sample(0, period) then
      started = time;
      count = pre(count) + 1;
    end when;
    y = time >= started and time < started + period/2;
  end Pulse;
  block Switch "One when its control is true"
    BooleanInput control "The switch's control";
    IntegerInput level "A level it multiplies";
    Real v "The switched value";
  equation
    v = if control then level else 0;
  end Switch;
  Pulse pulse "The source";
  Switch first "Connected with the pulse written second";
  Switch second "Connected with the pulse written first";
  Switch third "Connected through the first switch's input";
  output Real v1 = first.v "First switch";
  output Real v2 = second.v "Second switch";
  output Real v3 = third.v "Third switch";
equation
  connect(first.control, pulse.y);
  connect(pulse.y, second.control);
  connect(third.control, first.control);
  connect(first.level, pulse.count);
  connect(pulse.count, second.level);
  connect(third.level, first.level);
  annotation (experiment(StopTime = 1.6));
end BooleanConnections;
