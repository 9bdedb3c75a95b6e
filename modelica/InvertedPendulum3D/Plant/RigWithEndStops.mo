within InvertedPendulum3D.Plant;
model RigWithEndStops "The rig with the xy-table's limit switches at the ends of travel, as events"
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

  parameter Units.Position travel_limit = 0.3 "The limit switches close at +-this on both axes";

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

  Interfaces.BooleanOutput limit_x_pos "Limit switch at x = +travel_limit pressed";
  Interfaces.BooleanOutput limit_x_neg "Limit switch at x = -travel_limit pressed";
  Interfaces.BooleanOutput limit_y_pos "Limit switch at y = +travel_limit pressed";
  Interfaces.BooleanOutput limit_y_neg "Limit switch at y = -travel_limit pressed";

  Rig rig(l = l, g = g, a_x = a_x, b_x = b_x, a_y = a_y, b_y = b_y, V_max = V_max, psi_0 = psi_0, theta_0 = theta_0, x_0 = x_0, y_0 = y_0) "The rig behind the switches";
equation
  limit_x_pos = rig.x >= travel_limit;
  limit_x_neg = rig.x <= -travel_limit;
  limit_y_pos = rig.y >= travel_limit;
  limit_y_neg = rig.y <= -travel_limit;
  // towards a pressed switch the drive gets no voltage (the virtual rig's rule)
  rig.Vx = if limit_x_pos and Vx > 0 or limit_x_neg and Vx < 0 then 0 else Vx;
  rig.Vy = if limit_y_pos and Vy > 0 or limit_y_neg and Vy < 0 then 0 else Vy;
  psi = rig.psi;
  psi_dot = rig.psi_dot;
  x = rig.x;
  x_dot = rig.x_dot;
  theta = rig.theta;
  theta_dot = rig.theta_dot;
  y = rig.y;
  y_dot = rig.y_dot;
  X_B = rig.X_B;
  Y_B = rig.Y_B;
  Z_B = rig.Z_B;
  annotation(Documentation(info="<html>
<p>The limit switches of the virtual rig (<code>ip3d rig</code>, docs/bridge.md): a switch
closes when the cart reaches +-<code>travel_limit</code> (a state event) and its Boolean
output becomes true; while it is pressed the drive gets no voltage towards it, so the cart
coasts to rest under the axis's friction and can be driven back. As on the virtual rig,
there is no rigid stop behind the switch.</p>
</html>"), experiment(StopTime = 3));
end RigWithEndStops;
