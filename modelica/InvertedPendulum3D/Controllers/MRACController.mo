within InvertedPendulum3D.Controllers;
block MRACController "MRAC per plane on the observer's estimate: the same ports as LQRController"
  parameter Real A[8, 8] = Design.A "State matrix of the linear model";
  parameter Real B[8, 2] = Design.B "Input matrix of the linear model (per volt)";
  parameter Real C[4, 8] = Design.C "Measurement matrix: psi, x, theta, y";
  parameter Real L[8, 4] = Design.L "Observer gain";
  parameter Real gamma(min = 0) = Design.gamma "Adaptation gain";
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
  Interfaces.RealOutput K_x[4] "Adapted gain of the x plane (canonical coordinates)";
  Interfaces.RealOutput K_y[4] "Adapted gain of the y plane (canonical coordinates)";
  Observer observer(A = A, B = B, C = C, L = L, X_hat_start = {psi_hat_0, psi_dot_hat_0, x_hat_0,
    x_dot_hat_0, theta_hat_0, theta_dot_hat_0, y_hat_0, y_dot_hat_0}) "State observer";
  MRAC mrac_x(Tinv = Design.Tinv_x, K0 = Design.K0_x, gamma = gamma, V_max = V_max) "MRAC of the xz plane (psi, x; Vx)";
  MRAC mrac_y(Tinv = Design.Tinv_y, K0 = Design.K0_y, gamma = gamma, V_max = V_max) "MRAC of the yz plane (theta, y; Vy)";
equation
  observer.y_m = {psi_m, x_m, theta_m, y_m};
  observer.u = {mrac_x.u, mrac_y.u};
  mrac_x.z = {observer.X_hat[1], observer.X_hat[2], observer.X_hat[3] - x_ref, observer.X_hat[4]};
  mrac_y.z = {observer.X_hat[5], observer.X_hat[6], observer.X_hat[7] - y_ref, observer.X_hat[8]};
  mrac_x.r = 0;
  mrac_y.r = 0;
  Vx = mrac_x.u;
  Vy = mrac_y.u;
  K_x = mrac_x.K;
  K_y = mrac_y.K;
  {psi_hat, psi_dot_hat, x_hat, x_dot_hat, theta_hat, theta_dot_hat, y_hat, y_dot_hat} = observer.X_hat;
  annotation(Documentation(info="<html>
<p>Regulation (<code>r = 0</code>) of each plane about its setpoint: the adaptive gains
start at the LQR gains K0 of the canonical forms and adapt with <code>gamma</code>.</p>
</html>"));
end MRACController;
