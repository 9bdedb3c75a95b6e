within InvertedPendulum3D.Plant;
model RigWithDCDrives "The rig with each cart axis driven by an MSL permanent-magnet DC machine, an ideal gear, a rack and the cart's mass (needs MSL 4.0.0: --library)"
  parameter Units.Length l = Plant.rod_length "Rod length, joint to sphere centre (default: Plant.rod_length)";
  parameter Units.Acceleration g = Plant.gravity "Gravitational acceleration (default: Plant.gravity)";
  parameter Units.DampingCoefficient a_x = Plant.cart_pole_x "Velocity pole of the x axis the drive is made to match (default: Plant.cart_pole_x)";
  parameter Units.VoltageGain b_x = Plant.cart_gain_x "Voltage gain of the x axis the drive is made to match (default: Plant.cart_gain_x)";
  parameter Units.DampingCoefficient a_y = Plant.cart_pole_y "Velocity pole of the y axis the drive is made to match (default: Plant.cart_pole_y)";
  parameter Units.VoltageGain b_y = Plant.cart_gain_y "Voltage gain of the y axis the drive is made to match (default: Plant.cart_gain_y)";
  parameter Units.Voltage V_max(min = 0) = Plant.drive_limit "Saturation of the motor drives (default: Plant.drive_limit)";
  parameter Units.Angle psi_0 = 0 "Initial tilt psi";
  parameter Units.Angle theta_0 = 0 "Initial tilt theta";
  parameter Units.Position x_0 = 0 "Initial cart position along x";
  parameter Units.Position y_0 = 0 "Initial cart position along y";

  // the drives [assumption: the paper identifies only a and b; these are one choice that yields them]
  parameter Real R_a(unit = "Ohm") = 10 "Armature resistance of each DC machine";
  parameter Real L_a(unit = "H") = 1e-3 "Armature inductance (L_a/R_a = 0.1 ms, far below 1/a)";
  parameter Real J_r(unit = "kg.m2") = 1e-5 "Rotor inertia of each DC machine";
  parameter Real gear_ratio = 5 "Ideal gear, motor turns per pinion turn";
  parameter Real rack_ratio(unit = "rad/m") = 100 "Rack and pinion, pinion angle per cart travel (a 10 mm pinion)";
  parameter Real w_nominal(unit = "rad/s") = 300 "Nominal speed of the machines (with I_nominal, sets their EMF constant)";
  parameter Real I_nominal(unit = "A") = 1 "Nominal armature current";
  final parameter Real q(unit = "rad/m") = gear_ratio * rack_ratio "Motor angle per cart travel";
  // x'' = -(q^2 k^2 / (R_a M)) x' + (q k / (R_a M)) V with M = m + J_r q^2 the moving mass
  final parameter Real k_x(unit = "N.m/A") = a_x / (b_x * q) "EMF constant of the x machine (from a_x, b_x)";
  final parameter Real k_y(unit = "N.m/A") = a_y / (b_y * q) "EMF constant of the y machine (from a_y, b_y)";
  final parameter Real m_x(unit = "kg") = a_x / (b_x ^ 2 * R_a) - J_r * q ^ 2 "Cart mass moved by the x drive (from a_x, b_x)";
  final parameter Real m_y(unit = "kg") = a_y / (b_y ^ 2 * R_a) - J_r * q ^ 2 "Cart mass moved by the y drive (from a_y, b_y)";

  Interfaces.RealInput Vx(unit = "V") "Drive voltage of the x axis";
  Interfaces.RealInput Vy(unit = "V") "Drive voltage of the y axis";
  Interfaces.RealOutput psi(unit = "rad") "Tilt angle psi";
  Interfaces.RealOutput psi_dot(unit = "rad/s") "Angular rate of psi";
  Interfaces.RealOutput x(unit = "m") "Cart position along x";
  Interfaces.RealOutput x_dot(unit = "m/s") "Cart velocity along x";
  Interfaces.RealOutput theta(unit = "rad") "Tilt angle theta";
  Interfaces.RealOutput theta_dot(unit = "rad/s") "Angular rate of theta";
  Interfaces.RealOutput y(unit = "m") "Cart position along y";
  Interfaces.RealOutput y_dot(unit = "m/s") "Cart velocity along y";
  Interfaces.RealOutput X_B(unit = "m") "Sphere centre, x in the table frame (for the camera model)";
  Interfaces.RealOutput Y_B(unit = "m") "Sphere centre, y in the table frame (for the camera model)";
  Interfaces.RealOutput Z_B(unit = "m") "Sphere centre height above the joint (for the camera model)";
  Units.Voltage Vx_applied "Voltage the x drive delivers, after saturation";
  Units.Voltage Vy_applied "Voltage the y drive delivers, after saturation";

  Modelica.Electrical.Analog.Sources.SignalVoltage source_x "x drive's output stage";
  Modelica.Electrical.Analog.Basic.Ground ground_x;
  Modelica.Electrical.Machines.BasicMachines.DCMachines.DC_PermanentMagnet motor_x(
    VaNominal = k_x * w_nominal + R_a * I_nominal, IaNominal = I_nominal, wNominal = w_nominal,
    TaNominal = 293.15, TaRef = 293.15, TaOperational = 293.15, alpha20a = 0, Ra = R_a, La = L_a, Jr = J_r,
    la(i(start = 0, fixed = true))) "x axis motor";
  Modelica.Mechanics.Rotational.Components.IdealGear gear_x(ratio = gear_ratio);
  Modelica.Mechanics.Rotational.Components.IdealGearR2T rack_x(ratio = rack_ratio);
  Modelica.Mechanics.Translational.Components.Mass cart_x(m = m_x, s(start = x_0, fixed = true), v(start = 0, fixed = true)) "Cart mass on the x axis";

  Modelica.Electrical.Analog.Sources.SignalVoltage source_y "y drive's output stage";
  Modelica.Electrical.Analog.Basic.Ground ground_y;
  Modelica.Electrical.Machines.BasicMachines.DCMachines.DC_PermanentMagnet motor_y(
    VaNominal = k_y * w_nominal + R_a * I_nominal, IaNominal = I_nominal, wNominal = w_nominal,
    TaNominal = 293.15, TaRef = 293.15, TaOperational = 293.15, alpha20a = 0, Ra = R_a, La = L_a, Jr = J_r,
    la(i(start = 0, fixed = true))) "y axis motor";
  Modelica.Mechanics.Rotational.Components.IdealGear gear_y(ratio = gear_ratio);
  Modelica.Mechanics.Rotational.Components.IdealGearR2T rack_y(ratio = rack_ratio);
  Modelica.Mechanics.Translational.Components.Mass cart_y(m = m_y, s(start = y_0, fixed = true), v(start = 0, fixed = true)) "Cart mass on the y axis";

  Pendulum3D pendulum(l = l, g = g, psi_0 = psi_0, theta_0 = theta_0) "Rod on the cart";
equation
  Vx_applied = min(max(Vx, -V_max), V_max);
  Vy_applied = min(max(Vy, -V_max), V_max);
  source_x.v = Vx_applied;
  source_y.v = Vy_applied;
  connect(source_x.p, motor_x.pin_ap);
  connect(motor_x.pin_an, source_x.n);
  connect(source_x.n, ground_x.p);
  connect(motor_x.flange, gear_x.flange_a);
  connect(gear_x.flange_b, rack_x.flangeR);
  connect(rack_x.flangeT, cart_x.flange_a);
  connect(source_y.p, motor_y.pin_ap);
  connect(motor_y.pin_an, source_y.n);
  connect(source_y.n, ground_y.p);
  connect(motor_y.flange, gear_y.flange_a);
  connect(gear_y.flange_b, rack_y.flangeR);
  connect(rack_y.flangeT, cart_y.flange_a);
  pendulum.x_ddot = cart_x.a;
  pendulum.y_ddot = cart_y.a;
  pendulum.x = cart_x.s;
  pendulum.y = cart_y.s;
  x = cart_x.s;
  x_dot = cart_x.v;
  y = cart_y.s;
  y_dot = cart_y.v;
  connect(pendulum.psi, psi);
  connect(pendulum.psi_dot, psi_dot);
  connect(pendulum.theta, theta);
  connect(pendulum.theta_dot, theta_dot);
  connect(pendulum.X_B, X_B);
  connect(pendulum.Y_B, Y_B);
  connect(pendulum.Z_B, Z_B);
  annotation(experiment(StopTime = 2), Documentation(info="<html>
<p>The template for a more detailed plant: <code>Rig</code>'s interface, with each cart axis
an MSL 4.0.0 permanent-magnet DC machine (armature resistance and inductance, EMF, rotor
inertia) on a signal voltage, an ideal gear, a rack and pinion and the cart's mass. With the
armature inductance neglected the velocity obeys <code>x'' = -(q^2 k^2/(R_a M)) x' +
(q k/(R_a M)) V</code> (<code>q</code> motor angle per metre, <code>M = m + J_r q^2</code>), so
the EMF constant <code>k = a/(b q)</code> and the cart mass <code>m = a/(b^2 R_a) - J_r q^2</code>
give the identified <code>a</code> and <code>b</code> exactly; the inductance
(<code>L_a/R_a</code> = 0.1 ms) is the remaining difference. It needs the Modelica Standard
Library: <code>ip3d build --package modelica/InvertedPendulum3D --class
InvertedPendulum3D.Plant.RigWithDCDrives --library MSL</code>.</p>
</html>"));
end RigWithDCDrives;
