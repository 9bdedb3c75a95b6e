within InvertedPendulum3D;
package Plant "The rig: nonlinear rod, identified cart, their composition and the linear model"
  annotation(Documentation(info="<html>
<p><code>Pendulum3D</code> is the nonlinear rod of paper section 2, driven by the cart
accelerations. <code>Cart</code> is the identified two-axis table of section 3.
<code>Rig</code> connects them and is the plant most users import;
<code>LinearRig</code> is the linear model of section 4 with the same interface.</p>
</html>"));
end Plant;
