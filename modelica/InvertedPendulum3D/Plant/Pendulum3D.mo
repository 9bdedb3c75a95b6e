within InvertedPendulum3D.Plant;
model Pendulum3D "Nonlinear rod with a sphere on a two-axis joint, driven by the cart accelerations (paper section 2)"
  parameter Units.Length l = Plant.rod_length "Rod length, joint to sphere centre (default: Plant.rod_length)";
  parameter Units.Acceleration g = Plant.gravity "Gravitational acceleration (default: Plant.gravity)";
  parameter Units.Angle psi_0 = 0 "Initial tilt psi (rotation about the y axis, xz plane)";
  parameter Units.Angle theta_0 = 0 "Initial tilt theta (towards the y axis, yz plane)";

  Interfaces.RealInput x_ddot(unit = "m/s2") "Cart acceleration along x";
  Interfaces.RealInput y_ddot(unit = "m/s2") "Cart acceleration along y";
  Interfaces.RealInput x(unit = "m") "Cart position along x (places the sphere in the table frame)";
  Interfaces.RealInput y(unit = "m") "Cart position along y (places the sphere in the table frame)";

  Interfaces.RealOutput psi(unit = "rad", start = psi_0, fixed = true) "Tilt angle psi";
  Interfaces.RealOutput psi_dot(unit = "rad/s", start = 0, fixed = true) "Angular rate of psi";
  Interfaces.RealOutput theta(unit = "rad", start = theta_0, fixed = true) "Tilt angle theta";
  Interfaces.RealOutput theta_dot(unit = "rad/s", start = 0, fixed = true) "Angular rate of theta";
  Interfaces.RealOutput X_B(unit = "m") "Sphere centre, x in the table frame";
  Interfaces.RealOutput Y_B(unit = "m") "Sphere centre, y in the table frame";
  Interfaces.RealOutput Z_B(unit = "m") "Sphere centre height above the joint";
equation
  der(psi) = psi_dot;
  der(theta) = theta_dot;
  // The two Lagrange equations as the paper writes them, implicit in der(psi_dot) and
  // der(theta_dot); the model compiler solves them for the second derivatives.
  cos(theta)*cos(psi)*x_ddot + l*cos(theta)^2*der(psi_dot)
    - 2*l*sin(theta)*cos(theta)*theta_dot*psi_dot - g*sin(psi)*cos(theta) = 0;
  -sin(theta)*sin(psi)*x_ddot + cos(theta)*y_ddot + l*der(theta_dot)
    + l*sin(theta)*cos(theta)*psi_dot^2 - g*sin(theta)*cos(psi) = 0;
  X_B = x + l*cos(theta)*sin(psi);
  Y_B = y + l*sin(theta);
  Z_B = l*cos(theta)*cos(psi);
  annotation(Documentation(info="<html>
<p>Generalized coordinates <code>psi</code> and <code>theta</code>; with the joint at
(x, y) the sphere is at X_B = x + l cos(theta) sin(psi), Y_B = y + l sin(theta),
Z_B = l cos(theta) cos(psi). The equations of motion follow from Lagrange's equations with
the kinetic and potential energy of paper section 2; the sphere mass cancels out.</p>
<p>The rod starts at rest at (<code>psi_0</code>, <code>theta_0</code>). The inputs
<code>x</code> and <code>y</code> only place the sphere in the table frame; the dynamics
depend on the cart accelerations alone.</p>
</html>"));
end Pendulum3D;
