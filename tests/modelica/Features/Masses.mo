within Features;
model Masses "an array of components, each a damped oscillator"
  model Oscillator
    parameter Real k = 1;
    Real x(start = 1, fixed = true);
    Real v(start = 0, fixed = true);
  equation
    der(x) = v;
    der(v) = -k*x - 0.1*v;
  end Oscillator;
  Oscillator m[2](k = {1, 4});
  output Real x1 = m[1].x;
  output Real x2 = m[2].x;
end Masses;
