within InvertedPendulum3D.Examples;
model ClosedLoopMRACSampled "Rig with the SampledMRACController: the 123 Hz camera and the 1 kHz control law in one FMU"
  parameter Units.Angle psi_0 = 3*3.14159265358979/180 "Initial tilt psi (3 degrees)";
  parameter Units.Angle theta_0 = 3*3.14159265358979/180 "Initial tilt theta (3 degrees)";
  parameter Units.Position x_0 = 0.05 "Initial cart position along x";
  parameter Units.Position y_0 = 0.05 "Initial cart position along y";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  parameter Units.Time camera_latency(min = 0) = 0 "From a frame to its angles, at most one frame period";
  Interfaces.RealInput x_ref(unit = "m") "Cart position setpoint along x";
  Interfaces.RealInput y_ref(unit = "m") "Cart position setpoint along y";
  Interfaces.RealOutput psi(unit = "rad") "Tilt angle psi";
  Interfaces.RealOutput x(unit = "m") "Cart position along x";
  Interfaces.RealOutput theta(unit = "rad") "Tilt angle theta";
  Interfaces.RealOutput y(unit = "m") "Cart position along y";
  Interfaces.RealOutput Vx(unit = "V") "Drive voltage of the x axis";
  Interfaces.RealOutput Vy(unit = "V") "Drive voltage of the y axis";
  Plant.Rig rig(psi_0 = psi_0, theta_0 = theta_0, x_0 = x_0, y_0 = y_0, V_max = V_max) "The rig";
  Controllers.SampledMRACController controller(V_max = V_max, camera_latency = camera_latency,
    core(psi_hat_0 = psi_0, x_hat_0 = x_0, theta_hat_0 = theta_0, y_hat_0 = y_0)) "The controller with the rig's sampling";
equation
  controller.psi = rig.psi;
  controller.x = rig.x;
  controller.theta = rig.theta;
  controller.y = rig.y;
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
  annotation(Documentation(info="<html>
<p>ClosedLoopMRAC with the rig's sampling: the observer starts at the first measurement
with zero rates, the camera samples at 123 Hz (with <code>camera_latency</code>), the
encoders, the control law and the drives run at 1 kHz. The co-simulation of the Rig and
MRACController FMUs with the scenario's ideal sampled camera gives the same trajectory
(tests/test_sampled_loops.py).</p>
</html>"), experiment(StopTime = 5, Tolerance = 1e-8));
end ClosedLoopMRACSampled;
