within Features;
model Slices "array slices, linspace and cat"
  parameter Real A[2, 3] = [1, 2, 3; 4, 5, 6];
  output Real row_part[2] "A[2, 2:3]";
  output Real column[2] "A[:, 1]";
  output Real sub_block[2, 2] "A[:, 2:3]";
  output Real row[3] "A[1, :]";
  output Real spaced[3] "linspace(0, 1, 3)";
  output Real joined[4] "cat(1, {1, 2}, {x, 2*x})";
  output Real wide[2, 4] "cat(2, A[:, 1:2], [x, 0; 0, x])";
  Real x(start = 1, fixed = true);
equation
  der(x) = -x;
  row_part = A[2, 2:3];
  column = A[:, 1];
  sub_block = A[:, 2:3];
  row = A[1, :];
  spaced = linspace(0, 1, 3);
  joined = cat(1, {1, 2}, {x, 2*x});
  wide = cat(2, A[:, 1:2], [x, 0; 0, x]);
  annotation(experiment(StopTime = 1));
end Slices;
