within InvertedPendulum3D.Examples;
model ClosedLoopMRAC "Rig with the MRACController, ideal measurements"
  parameter Units.Angle psi_0 = 3*3.14159265358979/180 "Initial tilt psi (3 degrees)";
  parameter Units.Angle theta_0 = 3*3.14159265358979/180 "Initial tilt theta (3 degrees)";
  parameter Units.Position x_0 = 0.05 "Initial cart position along x";
  parameter Units.Position y_0 = 0.05 "Initial cart position along y";
  Interfaces.RealInput x_ref(unit = "m") "Cart position setpoint along x";
  Interfaces.RealInput y_ref(unit = "m") "Cart position setpoint along y";
  Interfaces.RealOutput psi(unit = "rad") "Tilt angle psi";
  Interfaces.RealOutput x(unit = "m") "Cart position along x";
  Interfaces.RealOutput theta(unit = "rad") "Tilt angle theta";
  Interfaces.RealOutput y(unit = "m") "Cart position along y";
  Interfaces.RealOutput Vx(unit = "V") "Drive voltage of the x axis";
  Interfaces.RealOutput Vy(unit = "V") "Drive voltage of the y axis";
  Plant.Rig rig(psi_0 = psi_0, theta_0 = theta_0, x_0 = x_0, y_0 = y_0) "The rig";
  // The observer starts at the first (ideal) measurement, the rates at zero, as a rig
  // start-up does; from zero it would see a 3 degree, 5 cm error at once.
  Controllers.MRACController controller(psi_hat_0 = psi_0, x_hat_0 = x_0, theta_hat_0 = theta_0,
    y_hat_0 = y_0)
    "The controller";
equation
  controller.psi_m = rig.psi;
  controller.x_m = rig.x;
  controller.theta_m = rig.theta;
  controller.y_m = rig.y;
  controller.x_ref = x_ref;
  controller.y_ref = y_ref;
  rig.Vx = controller.Vx;
  rig.Vy = controller.Vy;
  psi = rig.psi;
  x = rig.x;
  theta = rig.theta;
  y = rig.y;
  Vx = controller.Vx;
  Vy = controller.Vy;
  annotation(experiment(StartTime = 0, StopTime = 5, Tolerance = 1e-6, Interval = 0.001),
    Documentation(info="<html>
<p>From psi_0 = theta_0 = 3 degrees and the cart 5 cm off centre on both axes, the
controller brings the rod upright and the cart to (x_ref, y_ref). The measurements are
ideal (the plant's own angles and positions) and the observer starts at the initial
measurement with zero rates.</p>
</html>"));
end ClosedLoopMRAC;
