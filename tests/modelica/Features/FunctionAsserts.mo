within Features;
model FunctionAsserts "assert() in a function's algorithm: it holds only in the branch that runs"
  function rate "The decay rate: proportional above 0.5, constant below"
    input Real a "Gain";
    input Real b "Level";
    output Real y "Rate";
  algorithm
    assert(a > 0, "the gain must be positive");
    if b > 0.5 then
      assert(b < 10, "the level is above 10", AssertionLevel.warning);
      y := a*b;
    else
      assert(b > 0.1, "the level fell below 0.1");
      y := a*0.5;
    end if;
    return;
  end rate;
  parameter Real a = 2 "Gain";
  Real x(start = 12, fixed = true) "Level";
equation
  der(x) = -rate(a, x);
  annotation (experiment(StopTime = 1.9));
end FunctionAsserts;
