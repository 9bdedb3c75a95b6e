within Features;
model ComponentArrayFields "Fields of an array of components: indexed by a for loop's expression, and as a whole"
  connector Port "A step's port"
    Boolean occupied "Whether the stage is reached";
  end Port;
  function count "The number of true values"
    input Boolean b[3] "Values";
    output Integer n "How many are true";
  algorithm
    n := (if b[1] then 1 else 0) + (if b[2] then 1 else 0) + (if b[3] then 1 else 0);
  end count;
  parameter Integer n = 3 "Stages";
  Port port[n] "One port a stage";
  Integer reached "Stages reached";
  output Real level "The stages reached, as a Real";
equation
  for i in 1:n loop
    port[i].occupied = if i == 1 then time > 0.5 else port[i - 1].occupied and time > 0.5 + 0.25*(i - 1);
  end for;
  reached = count(port.occupied);
  level = reached;
  annotation (experiment(StopTime = 1.5));
end ComponentArrayFields;
