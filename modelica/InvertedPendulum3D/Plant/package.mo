within InvertedPendulum3D;
package Plant "The rig: nonlinear rod, identified cart, their composition and the linear model"
  constant Units.Voltage drive_limit = 24
    "Saturation of the motor drives in the experiment we run [assumption]: the default V_max of every plant and controller";
  constant Units.Length rod_length = 0.5
    "Length of the rig's rod, joint to sphere centre (paper): the default l of every plant";
  constant Real camera_rate(unit = "Hz") = 123
    "Frame rate of the rig's camera (paper): the default camera_rate of the sampled controllers";
  constant Units.Acceleration gravity = 9.81
    "Gravitational acceleration [assumption]: the default g of every plant";
  constant Units.DampingCoefficient cart_pole_x = 14.0056
    "Identified velocity pole of the cart's x axis, x'' = -a_x x' + b_x Vx (paper section 3): the default a_x of every plant";
  constant Units.VoltageGain cart_gain_x = 0.3375
    "Identified voltage gain of the cart's x axis (paper section 3): the default b_x of every plant";
  constant Units.DampingCoefficient cart_pole_y = 25.0
    "Identified velocity pole of the cart's y axis (paper section 3): the default a_y of every plant";
  constant Units.VoltageGain cart_gain_y = 0.5975
    "Identified voltage gain of the cart's y axis (paper section 3): the default b_y of every plant";
  annotation(Documentation(info="<html>
<p><code>Pendulum3D</code> is the nonlinear rod of paper section 2, driven by the cart
accelerations. <code>Cart</code> is the identified two-axis table of section 3.
<code>Rig</code> connects them and is the plant most users import. The linear model of
section 4 is not written here: <code>ip3d design</code> computes it from <code>Rig</code>
(its FMU's directional derivatives), so that it can never disagree with the plant.</p>
<p><code>drive_limit</code> is the one source of the drives' voltage limit: every
<code>V_max</code> of the plants and controllers defaults to it, and the scenarios, the
bridge and the virtual rig read it from the FMUs (an override is an experiment choice that
says so). 24 V [assumption: the paper gives no drive voltage]: with 12 V, the 123 Hz camera
and the default start (3 degrees, 5 cm) the LQR loop of the paper's weights saturates into
a growing oscillation and loses the rod (docs/cosim.md).</p>
<p><code>rod_length</code> and <code>camera_rate</code> are the one source of the rod's
length and the camera's frame rate in the package: every <code>l</code> and every
<code>camera_rate</code> defaults to them. The Python side reads <code>l</code> from the
plant FMU (the scenarios' vision sensor, the virtual rig's renderer, the bridge's default
<code>--rod-length</code>); its camera model (<code>cosim/vision/camera.py</code>) states the same
frame rate, and <code>tests/test_one_source.py</code> holds the two together.</p>
</html>"));
end Plant;
