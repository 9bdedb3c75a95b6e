within InvertedPendulum3D.Controllers;
block Observer "Full-order continuous-time observer of the eight states (paper section 5)"
  parameter Real A[8, 8] = Design.A "State matrix of the linear model";
  parameter Real B[8, 2] = Design.B "Input matrix of the linear model (per volt)";
  parameter Real C[4, 8] = Design.C "Measurement matrix: psi, x, theta, y";
  parameter Real L[8, 4] = Design.L "Observer gain (LQR on the dual problem)";
  Interfaces.RealInput u[2](each unit = "V") "Drive voltages Vx, Vy applied to the plant";
  Interfaces.RealInput y_m[4] "Measurements psi [rad], x [m], theta [rad], y [m]";
  parameter Real X_hat_start[8] = zeros(8)
    "Start of the estimate psi, psi_dot, x, x_dot, theta, theta_dot, y, y_dot (SI units)";
  Interfaces.RealOutput X_hat[8](start = X_hat_start, each fixed = true)
    "Estimate of psi, psi_dot, x, x_dot, theta, theta_dot, y, y_dot (SI units)";
equation
  der(X_hat) = A*X_hat + B*u + L*(y_m - C*X_hat);
  annotation(Documentation(info="<html>
<p><code>der(X_hat) = A X_hat + B u + L (y_m - C X_hat)</code>. The estimate starts at
<code>X_hat_start</code>, zero by default (the upright equilibrium with the cart in the
middle).</p>
</html>"));
end Observer;
