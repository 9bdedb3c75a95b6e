within InvertedPendulum3D.Controllers;
block MRAC "Model reference adaptive control of one plane (Winsor and Roy 1968, paper section 6)"
  parameter Real Am[4, 4] = Design.Am "Reference model, 4th-order ITAE in companion form";
  parameter Real Bm[4] = {0, 0, 0, 1} "Input vector of the reference model";
  parameter Real Tinv[4, 4] "Inverse of the similarity transform: z_p = Tinv [angle, rate, position, velocity]";
  parameter Real p4[4] = Design.p4 "Last column of P (P Am + Am' P = -Q): B' P e = p4 * e";
  parameter Real gamma(min = 0) = Design.gamma "Adaptation gain";
  parameter Real K0[4] "Initial gain (LQR on the canonical form)";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  Interfaces.RealInput z[4] "State of the plane relative to the setpoint: angle [rad], rate [rad/s], position [m], velocity [m/s]";
  Interfaces.RealInput r "Input of the reference model (0 for regulation)";
  Interfaces.RealOutput u(unit = "V") "Drive voltage, saturated";
  Interfaces.RealOutput K[4](start = K0, each fixed = true) "Adapted gain on the canonical state";
  Real z_m[4](each start = 0, each fixed = true) "State of the reference model";
  Real z_p[4] "Plant state in controllable canonical coordinates";
  Real e[4] "Model following error z_m - z_p";
  Real u_unsaturated(unit = "V") "Voltage before the saturation";
equation
  z_p = Tinv*z;
  e = z_m - z_p;
  der(z_m) = Am*z_m + Bm*r;
  der(K) = -gamma*(p4*e)*z_p;
  u_unsaturated = -K*z_p;
  u = min(max(u_unsaturated, -V_max), V_max);
  annotation(Documentation(info="<html>
<p>Control law <code>u = -K z_p</code>, adaptive law
<code>der(K) = -gamma (B' P e) z_p'</code> with <code>e = z_m - z_p</code> and
<code>B' P e = p14 e1 + p24 e2 + p34 e3 + p44 e4</code>: with
<code>V = e' P e + tr((K - K*)(K - K*)')/gamma</code> the law makes
<code>der(V) = -e' Q e</code>, K* being the gain that matches the plant to the reference
model. The reference model starts at rest at zero.</p>
</html>"));
end MRAC;
