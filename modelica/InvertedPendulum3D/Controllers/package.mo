within InvertedPendulum3D;
package Controllers "LQR with a full-order observer and MRAC, designed from the plant model"
  annotation(Documentation(info="<html>
<p>The controllers of paper sections 5 and 6. <code>LQRController</code> and
<code>MRACController</code> are the blocks users deploy (as FMUs): both take the four
measurements <code>psi_m, x_m, theta_m, y_m</code> and the cart setpoints
<code>x_ref, y_ref</code>, and give the drive voltages <code>Vx, Vy</code> and the state
estimates.</p>
<p>The numbers of the design are in <code>Design</code>, a package written by the FMU
build (<code>ip3d build</code>) from the design step (<code>ip3d design</code>), which
linearizes the <code>Plant.Rig</code> model; every block takes them as parameter defaults
that can be overridden.</p>
</html>"));
end Controllers;
