within Features;
model WhileLoop "A function with a while loop over a table and an index it computes (MSL's TimeTable), called in a when-statement of an algorithm for its two results"
  function find "The last row of a table whose time is at most t, and its value"
    input Real table[:, 2];
    input Real t;
    output Integer row;
    output Real value;
  protected
    Integer n = size(table, 1);
    Real gap "Assigned in one branch only (read nowhere else)";
  algorithm
    row := 1;
    while row < n and table[row + 1, 1] <= t loop
      row := row + 1;
    end while;
    if row < n then
      gap := table[row + 1, 1] - t;
      value := table[row, 2] + 0*gap;
    else
      value := table[row, 2];
    end if;
  end find;
  parameter Real table[4, 2] = [0, 1; 1, 3; 2, 7; 3, 15] "Times and values";
  Integer row(start = 1, fixed = true) "Row of the current second (found at each sample)";
  discrete Real value(start = 1, fixed = true) "Its value: 1, 3 from 1 s, 7 from 2 s, 15 from 3 s";
  Real x(start = 0, fixed = true) "Integral of value";
algorithm
  when sample(0, 0.5) then
    (row, value) := find(table, time);
  end when;
equation
  der(x) = value;
  annotation(experiment(StopTime = 3.5));
end WhileLoop;
