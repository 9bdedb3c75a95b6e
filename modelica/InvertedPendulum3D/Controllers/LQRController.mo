within InvertedPendulum3D.Controllers;
block LQRController "LQR with a full-order observer: measurements and setpoints in, voltages out"
  parameter Real A[8, 8] = Design.A "State matrix of the linear model";
  parameter Real B[8, 2] = Design.B "Input matrix of the linear model (per volt)";
  parameter Real C[4, 8] = Design.C "Measurement matrix: psi, x, theta, y";
  parameter Real L[8, 4] = Design.L "Observer gain";
  parameter Real K[2, 8] = Design.K "LQR gain (rows Vx, Vy)";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  parameter Units.Angle psi_hat_0 = 0 "Start of the observer's psi (a system sets the first measurement)";
  parameter Units.AngularVelocity psi_dot_hat_0 = 0 "Start of the observer's rate of psi";
  parameter Units.Position x_hat_0 = 0 "Start of the observer's cart position x (a system sets the first measurement)";
  parameter Units.Velocity x_dot_hat_0 = 0 "Start of the observer's cart velocity x";
  parameter Units.Angle theta_hat_0 = 0 "Start of the observer's theta (a system sets the first measurement)";
  parameter Units.AngularVelocity theta_dot_hat_0 = 0 "Start of the observer's rate of theta";
  parameter Units.Position y_hat_0 = 0 "Start of the observer's cart position y (a system sets the first measurement)";
  parameter Units.Velocity y_dot_hat_0 = 0 "Start of the observer's cart velocity y";
  Interfaces.RealInput psi_m(unit = "rad") "Measured tilt psi";
  Interfaces.RealInput x_m(unit = "m") "Measured cart position x";
  Interfaces.RealInput theta_m(unit = "rad") "Measured tilt theta";
  Interfaces.RealInput y_m(unit = "m") "Measured cart position y";
  Interfaces.RealInput x_ref(unit = "m") "Cart position setpoint along x";
  Interfaces.RealInput y_ref(unit = "m") "Cart position setpoint along y";
  Interfaces.RealOutput Vx(unit = "V") "Drive voltage of the x axis";
  Interfaces.RealOutput Vy(unit = "V") "Drive voltage of the y axis";
  Interfaces.RealOutput psi_hat(unit = "rad") "Estimated tilt psi";
  Interfaces.RealOutput psi_dot_hat(unit = "rad/s") "Estimated rate of psi";
  Interfaces.RealOutput x_hat(unit = "m") "Estimated cart position x";
  Interfaces.RealOutput x_dot_hat(unit = "m/s") "Estimated cart velocity x";
  Interfaces.RealOutput theta_hat(unit = "rad") "Estimated tilt theta";
  Interfaces.RealOutput theta_dot_hat(unit = "rad/s") "Estimated rate of theta";
  Interfaces.RealOutput y_hat(unit = "m") "Estimated cart position y";
  Interfaces.RealOutput y_dot_hat(unit = "m/s") "Estimated cart velocity y";
  Observer observer(A = A, B = B, C = C, L = L, X_hat_start = {psi_hat_0, psi_dot_hat_0, x_hat_0,
    x_dot_hat_0, theta_hat_0, theta_dot_hat_0, y_hat_0, y_dot_hat_0}) "State observer";
  LQR lqr(K = K, V_max = V_max) "State feedback";
equation
  observer.y_m = {psi_m, x_m, theta_m, y_m};
  observer.u = {lqr.Vx, lqr.Vy};
  lqr.X_hat = observer.X_hat;
  lqr.x_ref = x_ref;
  lqr.y_ref = y_ref;
  Vx = lqr.Vx;
  Vy = lqr.Vy;
  {psi_hat, psi_dot_hat, x_hat, x_dot_hat, theta_hat, theta_dot_hat, y_hat, y_dot_hat} = observer.X_hat;
  annotation(Documentation(info="<html>
<p>The FMU users deploy against the rig. The observer sees the saturated voltages the
controller commands.</p>
</html>"));
end LQRController;
