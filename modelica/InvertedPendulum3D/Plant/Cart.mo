within InvertedPendulum3D.Plant;
model Cart "Identified two-axis cart: first-order velocity response to the drive voltage (paper section 3)"
  parameter Units.DampingCoefficient a_x = Plant.cart_pole_x "Velocity pole of the x axis, x'' = -a_x x' + b_x Vx (default: Plant.cart_pole_x)";
  parameter Units.VoltageGain b_x = Plant.cart_gain_x "Voltage gain of the x axis (default: Plant.cart_gain_x)";
  parameter Units.DampingCoefficient a_y = Plant.cart_pole_y "Velocity pole of the y axis, y'' = -a_y y' + b_y Vy (default: Plant.cart_pole_y)";
  parameter Units.VoltageGain b_y = Plant.cart_gain_y "Voltage gain of the y axis (default: Plant.cart_gain_y)";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  parameter Units.Position x_0 = 0 "Initial cart position along x";
  parameter Units.Position y_0 = 0 "Initial cart position along y";

  Interfaces.RealInput Vx(unit = "V") "Drive voltage of the x axis";
  Interfaces.RealInput Vy(unit = "V") "Drive voltage of the y axis";

  Interfaces.RealOutput x(unit = "m", start = x_0, fixed = true) "Cart position along x";
  Interfaces.RealOutput x_dot(unit = "m/s", start = 0, fixed = true) "Cart velocity along x";
  Interfaces.RealOutput x_ddot(unit = "m/s2") "Cart acceleration along x";
  Interfaces.RealOutput y(unit = "m", start = y_0, fixed = true) "Cart position along y";
  Interfaces.RealOutput y_dot(unit = "m/s", start = 0, fixed = true) "Cart velocity along y";
  Interfaces.RealOutput y_ddot(unit = "m/s2") "Cart acceleration along y";
  Units.Voltage Vx_applied "Voltage the x drive delivers, after saturation";
  Units.Voltage Vy_applied "Voltage the y drive delivers, after saturation";
equation
  Vx_applied = min(max(Vx, -V_max), V_max);
  Vy_applied = min(max(Vy, -V_max), V_max);
  der(x) = x_dot;
  der(y) = y_dot;
  x_ddot = -a_x*x_dot + b_x*Vx_applied;
  y_ddot = -a_y*y_dot + b_y*Vy_applied;
  der(x_dot) = x_ddot;
  der(y_dot) = y_ddot;
  annotation(Documentation(info="<html>
<p>Each axis of the xy-table answers a voltage step with a first-order velocity response
and no overshoot; the paper fits <code>x'' = -14.0056 x' + 0.3375 Vx</code> and
<code>y'' = -25.0 y' + 0.5975 Vy</code>. The drive voltage saturates at
<code>V_max</code> (by default <code>Plant.drive_limit</code>).</p>
</html>"));
end Cart;
