within InvertedPendulum3D.Controllers;
block SampledLQRController "LQRController as the rig runs it: camera frames at camera_rate with latency, the control law at 1/control_period"
  parameter Real camera_rate(unit = "Hz", min = 0) = Plant.camera_rate "Camera frame rate (default: Plant.camera_rate)";
  parameter Units.Time camera_latency(min = 0) = 0 "From a frame to its angles, at most one frame period";
  parameter Units.Time control_period(min = 0) = 0.001 "Period of the control law, the encoders and the drives";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  Interfaces.RealInput psi(unit = "rad") "Tilt psi of the rod (what the camera sees)";
  Interfaces.RealInput x(unit = "m") "Cart position x (what the encoder counts)";
  Interfaces.RealInput theta(unit = "rad") "Tilt theta of the rod (what the camera sees)";
  Interfaces.RealInput y(unit = "m") "Cart position y (what the encoder counts)";
  Interfaces.RealInput x_ref(unit = "m") "Cart position setpoint along x";
  Interfaces.RealInput y_ref(unit = "m") "Cart position setpoint along y";
  Interfaces.RealOutput Vx(unit = "V") "Drive voltage of the x axis, held";
  Interfaces.RealOutput Vy(unit = "V") "Drive voltage of the y axis, held";
  Interfaces.RealOutput psi_m(unit = "rad") "Camera's psi";
  Interfaces.RealOutput theta_m(unit = "rad") "Camera's theta";
  RigSampling sampling(camera_rate = camera_rate, camera_latency = camera_latency,
    control_period = control_period) "Camera, encoders and drives on the control clock";
  LQRController core(V_max = V_max) "The continuous controller between the samples";
equation
  sampling.psi = psi;
  sampling.x = x;
  sampling.theta = theta;
  sampling.y = y;
  core.psi_m = sampling.psi_m;
  core.x_m = sampling.x_m;
  core.theta_m = sampling.theta_m;
  core.y_m = sampling.y_m;
  sampling.x_ref = x_ref;
  sampling.y_ref = y_ref;
  core.x_ref = sampling.x_ref_m;
  core.y_ref = sampling.y_ref_m;
  sampling.Vx_law = core.Vx;
  sampling.Vy_law = core.Vy;
  Vx = sampling.Vx;
  Vy = sampling.Vy;
  psi_m = sampling.psi_m;
  theta_m = sampling.theta_m;
  annotation(Documentation(info="<html>
<p>The LQRController FMU as the co-simulation and the rig run it, in one model: its
observer integrates between the ticks with the held measurements, and the drives get its
voltage at each tick of the control clock, held (RigSampling).</p>
</html>"));
end SampledLQRController;
