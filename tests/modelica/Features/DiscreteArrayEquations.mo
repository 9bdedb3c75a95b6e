within Features;
model DiscreteArrayEquations "An array equation of discrete fields and a for loop of if-equations on cardinality() (MSL's StateGraph Alternative and CompositeStep)"
  connector Port "A transition's port"
    Boolean set "Whether it fires";
    Boolean reset "Whether it resets";
  end Port;
  model Split "Branches of a split"
    parameter Integer n = 2 "Branches";
    input Boolean flag "What every branch sets";
    Port split[n] "One port a branch";
  equation
    split.set = fill(flag, n);
    for i in 1:n loop
      if cardinality(split[i]) == 0 then
        split[i].reset = false;
      end if;
    end for;
  end Split;
  Split s(n = 3, flag = time > 0.5) "Three branches, none connected";
  Integer count "Branches set, plus 10 a branch reset";
equation
  count = (if s.split[1].set then 1 else 0) + (if s.split[3].set then 1 else 0)
    + (if s.split[2].reset then 10 else 0) + (if s.split[3].reset then 10 else 0);
  annotation (experiment(StopTime = 1));
end DiscreteArrayEquations;
