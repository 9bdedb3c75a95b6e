within InvertedPendulum3D.Controllers;
block RigSampling "What the rig's computer sees and sends: camera frames with latency, encoders and drives at the control rate"
  parameter Real camera_rate(unit = "Hz", min = 0) = Plant.camera_rate "Camera frame rate (default: Plant.camera_rate)";
  parameter Units.Time camera_latency(min = 0) = 0 "From a frame to its angles, at most one frame period";
  parameter Units.Time control_period(min = 0) = 0.001 "Period of the control law, the encoders and the drives";
  Interfaces.RealInput psi(unit = "rad") "Tilt psi of the rod (what the camera sees)";
  Interfaces.RealInput x(unit = "m") "Cart position x (what the encoder counts)";
  Interfaces.RealInput theta(unit = "rad") "Tilt theta of the rod (what the camera sees)";
  Interfaces.RealInput y(unit = "m") "Cart position y (what the encoder counts)";
  Interfaces.RealInput x_ref(unit = "m") "Cart position setpoint along x";
  Interfaces.RealInput y_ref(unit = "m") "Cart position setpoint along y";
  Interfaces.RealInput Vx_law(unit = "V") "Voltage the control law asks for, x axis";
  Interfaces.RealInput Vy_law(unit = "V") "Voltage the control law asks for, y axis";
  discrete Interfaces.RealOutput psi_m(unit = "rad", start = 0) "Camera's psi, held";
  discrete Interfaces.RealOutput x_m(unit = "m", start = 0) "Encoder's x, held";
  discrete Interfaces.RealOutput theta_m(unit = "rad", start = 0) "Camera's theta, held";
  discrete Interfaces.RealOutput y_m(unit = "m", start = 0) "Encoder's y, held";
  discrete Interfaces.RealOutput x_ref_m(unit = "m", start = 0) "Setpoint x as the computer reads it, held";
  discrete Interfaces.RealOutput y_ref_m(unit = "m", start = 0) "Setpoint y as the computer reads it, held";
  discrete Interfaces.RealOutput Vx(unit = "V", start = 0) "Voltage the x drive gets, held";
  discrete Interfaces.RealOutput Vy(unit = "V", start = 0) "Voltage the y drive gets, held";
protected
  parameter Units.Time frame_period = 1/camera_rate "Camera frame period";
  discrete Units.Time next_frame(start = 0) "When the camera takes its next frame";
  discrete Units.Time release_at(start = 0) "When the frame in flight reaches the computer";
  discrete Boolean in_flight(start = false) "A frame is on its way";
  discrete Real psi_frame(unit = "rad", start = 0) "psi of the frame in flight";
  discrete Real theta_frame(unit = "rad", start = 0) "theta of the frame in flight";
  Boolean frame_due "A frame is taken at this tick";
  Boolean new_arrives "The frame taken now is released at once (no latency)";
  Boolean old_arrives "The frame in flight is released at this tick";
equation
  // Everything happens on the ticks of the control clock, as in the co-simulation, whose
  // camera block is polled at each communication point (ip3d.cosim.blocks.SampledSensor).
  when {initial(), sample(0, control_period)} then
    frame_due = time >= pre(next_frame) - 1e-9*frame_period;
    next_frame = if frame_due then pre(next_frame) + frame_period else pre(next_frame);
    new_arrives = frame_due and camera_latency <= 1e-9*frame_period;
    old_arrives = pre(in_flight) and time >= pre(release_at) - 1e-9*frame_period;
    in_flight = frame_due and not new_arrives or pre(in_flight) and not old_arrives and not frame_due;
    release_at = if frame_due then pre(next_frame) + camera_latency else pre(release_at);
    psi_frame = if frame_due then psi else pre(psi_frame);
    theta_frame = if frame_due then theta else pre(theta_frame);
    // before the first frame arrives the computer has the first one (the start-up reading)
    psi_m = if initial() or new_arrives then psi elseif old_arrives then pre(psi_frame) else pre(psi_m);
    theta_m = if initial() or new_arrives then theta elseif old_arrives then pre(theta_frame) else pre(theta_m);
    x_m = x;
    y_m = y;
    x_ref_m = x_ref;
    y_ref_m = y_ref;
    Vx = Vx_law;
    Vy = Vy_law;
  end when;
  annotation(Documentation(info="<html>
<p>The sampling of the rig's computer in front of a continuous controller: at every tick of
the control clock the encoders and the setpoints are read and the drives get the control
law's voltage,
held until the next tick; the camera takes a frame at the first tick at or after each
frame time and its angles arrive <code>camera_latency</code> later (at the first tick at
or after that). This is how the co-simulation's camera block, polled at each
communication point, samples and holds, so the monolithic sampled loops and the
co-simulation agree. <code>camera_latency</code> must not exceed one frame period (one
frame in flight).</p>
</html>"));
end RigSampling;
