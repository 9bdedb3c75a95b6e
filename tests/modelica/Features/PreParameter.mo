within Features;
model PreParameter "pre(latch) = p in an initial equation, latch defined by an equation and p a Boolean parameter with a literal default (MSL's Logical.Pre): the start is p's default, and p is kept there"
  parameter Boolean pre_latch_start = true "Start of pre(latch)";
  Boolean u "time > 0.5";
  Boolean latch "pre(latch) or u: true from the start (pre_latch_start), else from 0.5 s";
initial equation
  pre(latch) = pre_latch_start;
equation
  u = time > 0.5;
  latch = pre(latch) or u;
  annotation(experiment(StopTime = 1));
end PreParameter;
