within Features;
model OpAmpLoops "op-amp loops with limits: an amplifier and a Schmitt trigger, whose branch is its last one"
  parameter Real V0 = 1000 "open-loop gain";
  parameter Real Vs = 10 "supply: the outputs' limits";
  parameter Real k = 0.1 "the trigger's feedback: it switches at u = +-k*Vs";
  Real u "input";
  Real amp(start = 0) "non-inverting amplifier's output, gain 2";
  Real ampIn "amplifier's input difference";
  Real trigger(start = 0) "inverting Schmitt trigger's output";
  Real triggerIn "trigger's input difference";
equation
  u = -2*cos(2*3.141592653589793*time);
  ampIn = u - amp/2;
  amp = noEvent(if V0*ampIn > Vs then Vs else if V0*ampIn < -Vs then -Vs else V0*ampIn);
  triggerIn = k*trigger - u;
  trigger = noEvent(if V0*triggerIn > Vs then Vs else if V0*triggerIn < -Vs then -Vs else V0*triggerIn);
  annotation(experiment(StopTime = 1));
end OpAmpLoops;
