within InvertedPendulum3D.Plant;
model LinearRig "Linear model of the rig about the upright equilibrium (paper section 4), same interface as Rig"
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
  Interfaces.RealOutput psi(unit = "rad", start = psi_0, fixed = true) "Tilt angle psi";
  Interfaces.RealOutput psi_dot(unit = "rad/s", start = 0, fixed = true) "Angular rate of psi";
  Interfaces.RealOutput x(unit = "m", start = x_0, fixed = true) "Cart position along x";
  Interfaces.RealOutput x_dot(unit = "m/s", start = 0, fixed = true) "Cart velocity along x";
  Interfaces.RealOutput theta(unit = "rad", start = theta_0, fixed = true) "Tilt angle theta";
  Interfaces.RealOutput theta_dot(unit = "rad/s", start = 0, fixed = true) "Angular rate of theta";
  Interfaces.RealOutput y(unit = "m", start = y_0, fixed = true) "Cart position along y";
  Interfaces.RealOutput y_dot(unit = "m/s", start = 0, fixed = true) "Cart velocity along y";
  Interfaces.RealOutput X_B(unit = "m") "Sphere centre, x in the table frame (linearized)";
  Interfaces.RealOutput Y_B(unit = "m") "Sphere centre, y in the table frame (linearized)";
  Interfaces.RealOutput Z_B(unit = "m") "Sphere centre height above the joint (linearized)";
  Units.Voltage Vx_applied "Voltage the x drive delivers, after saturation";
  Units.Voltage Vy_applied "Voltage the y drive delivers, after saturation";
  Units.Acceleration x_ddot "Cart acceleration along x";
  Units.Acceleration y_ddot "Cart acceleration along y";
equation
  Vx_applied = min(max(Vx, -V_max), V_max);
  Vy_applied = min(max(Vy, -V_max), V_max);
  // xz plane: psi, x driven by Vx
  der(psi) = psi_dot;
  der(psi_dot) = g/l*psi - x_ddot/l;
  der(x) = x_dot;
  x_ddot = -a_x*x_dot + b_x*Vx_applied;
  der(x_dot) = x_ddot;
  // yz plane: theta, y driven by Vy
  der(theta) = theta_dot;
  der(theta_dot) = g/l*theta - y_ddot/l;
  der(y) = y_dot;
  y_ddot = -a_y*y_dot + b_y*Vy_applied;
  der(y_dot) = y_ddot;
  X_B = x + l*psi;
  Y_B = y + l*theta;
  Z_B = l;
  annotation(Documentation(info="<html>
<p>The linearization of <code>Rig</code> about <code>psi = theta = 0</code> at rest:
<code>psi'' = (g/l) psi - x''/l</code>, <code>theta'' = (g/l) theta - y''/l</code> with the
identified cart, so that <code>X' = A X + B U</code> with the state
<code>X = [psi, psi', x, x', theta, theta', y, y']</code> and <code>U = [Vx, Vy]</code>.
The two planes decouple. The drive saturation at <code>V_max</code> is kept so that both
models see the same voltages; inside the limits the model is exactly linear.</p>
</html>"));
end LinearRig;
