within;
package InvertedPendulum3D "3D inverted pendulum on an xy-table: plant, controllers and examples"
  annotation(version = "0.1.0", Documentation(info="<html>
<p>Models of the 3D inverted pendulum rig: a rod of length <code>l</code> stands on a
two-axis joint on a cart that an xy-table moves in the horizontal plane; a white sphere at
the top of the rod is seen by a camera. The equations are those of the reference paper
(see <code>shared/spec/paper.md</code> of the project): the nonlinear rod of section 2, the
identified cart of section 3 and the linear model of section 4.</p>
<p>The package is self-contained: it declares its own SI types (<code>Units</code>) and
signal connectors (<code>Interfaces</code>) and does not use the Modelica Standard
Library.</p>
</html>"));
end InvertedPendulum3D;
