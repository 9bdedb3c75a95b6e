within InvertedPendulum3D.Plant;
model Rig "The rig: identified cart carrying the nonlinear rod; voltages in, the paper's eight states out"
  parameter Units.Length l = Plant.rod_length "Rod length, joint to sphere centre (default: Plant.rod_length)";
  parameter Units.Acceleration g = Plant.gravity "Gravitational acceleration (default: Plant.gravity)";
  parameter Units.DampingCoefficient a_x = Plant.cart_pole_x "Velocity pole of the x axis (default: Plant.cart_pole_x)";
  parameter Units.VoltageGain b_x = Plant.cart_gain_x "Voltage gain of the x axis (default: Plant.cart_gain_x)";
  parameter Units.DampingCoefficient a_y = Plant.cart_pole_y "Velocity pole of the y axis (default: Plant.cart_pole_y)";
  parameter Units.VoltageGain b_y = Plant.cart_gain_y "Voltage gain of the y axis (default: Plant.cart_gain_y)";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  parameter Units.Angle psi_0 = 0 "Initial tilt psi";
  parameter Units.Angle theta_0 = 0 "Initial tilt theta";
  parameter Units.Position x_0 = 0 "Initial cart position along x";
  parameter Units.Position y_0 = 0 "Initial cart position along y";

  Interfaces.RealInput Vx(unit = "V") "Drive voltage of the x axis";
  Interfaces.RealInput Vy(unit = "V") "Drive voltage of the y axis";
  Interfaces.RealOutput psi(unit = "rad") "Tilt angle psi";
  Interfaces.RealOutput psi_dot(unit = "rad/s") "Angular rate of psi";
  Interfaces.RealOutput x(unit = "m") "Cart position along x";
  Interfaces.RealOutput x_dot(unit = "m/s") "Cart velocity along x";
  Interfaces.RealOutput theta(unit = "rad") "Tilt angle theta";
  Interfaces.RealOutput theta_dot(unit = "rad/s") "Angular rate of theta";
  Interfaces.RealOutput y(unit = "m") "Cart position along y";
  Interfaces.RealOutput y_dot(unit = "m/s") "Cart velocity along y";
  Interfaces.RealOutput X_B(unit = "m") "Sphere centre, x in the table frame (for the camera model)";
  Interfaces.RealOutput Y_B(unit = "m") "Sphere centre, y in the table frame (for the camera model)";
  Interfaces.RealOutput Z_B(unit = "m") "Sphere centre height above the joint (for the camera model)";

  Cart cart(a_x = a_x, b_x = b_x, a_y = a_y, b_y = b_y, V_max = V_max, x_0 = x_0, y_0 = y_0) "Two-axis cart";
  Pendulum3D pendulum(l = l, g = g, psi_0 = psi_0, theta_0 = theta_0) "Rod on the cart";
equation
  connect(Vx, cart.Vx);
  connect(Vy, cart.Vy);
  connect(cart.x_ddot, pendulum.x_ddot);
  connect(cart.y_ddot, pendulum.y_ddot);
  connect(cart.x, pendulum.x);
  connect(cart.y, pendulum.y);
  connect(pendulum.psi, psi);
  connect(pendulum.psi_dot, psi_dot);
  connect(cart.x, x);
  connect(cart.x_dot, x_dot);
  connect(pendulum.theta, theta);
  connect(pendulum.theta_dot, theta_dot);
  connect(cart.y, y);
  connect(cart.y_dot, y_dot);
  connect(pendulum.X_B, X_B);
  connect(pendulum.Y_B, Y_B);
  connect(pendulum.Z_B, Z_B);
  annotation(Documentation(info="<html>
<p>The plant FMU most users import. Inputs <code>Vx</code>, <code>Vy</code> [V]; outputs
the state of paper section 4 in its order, <code>psi, psi_dot, x, x_dot, theta,
theta_dot, y, y_dot</code>, then the sphere position <code>X_B, Y_B, Z_B</code> that a
camera model needs. The rod starts at rest at (<code>psi_0</code>, <code>theta_0</code>),
the cart at rest at (<code>x_0</code>, <code>y_0</code>).</p>
</html>"));
end Rig;
