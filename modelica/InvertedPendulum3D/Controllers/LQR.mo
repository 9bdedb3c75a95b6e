within InvertedPendulum3D.Controllers;
block LQR "State feedback u = -K (X_hat - X_ref) with the drive saturation"
  parameter Real K[2, 8] = Design.K "LQR gain (rows Vx, Vy; SI state units per volt)";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  Interfaces.RealInput X_hat[8] "State estimate psi, psi_dot, x, x_dot, theta, theta_dot, y, y_dot";
  Interfaces.RealInput x_ref(unit = "m") "Cart position setpoint along x";
  Interfaces.RealInput y_ref(unit = "m") "Cart position setpoint along y";
  Interfaces.RealOutput Vx(unit = "V") "Drive voltage of the x axis, saturated";
  Interfaces.RealOutput Vy(unit = "V") "Drive voltage of the y axis, saturated";
  Real u[2](each unit = "V") "Voltages before the saturation";
equation
  u = -K*(X_hat - {0, 0, x_ref, 0, 0, 0, y_ref, 0});
  Vx = min(max(u[1], -V_max), V_max);
  Vy = min(max(u[2], -V_max), V_max);
  annotation(Documentation(info="<html>
<p>The setpoint acts on the cart positions only: the rod upright, the cart at
(<code>x_ref</code>, <code>y_ref</code>) at rest.</p>
</html>"));
end LQR;
