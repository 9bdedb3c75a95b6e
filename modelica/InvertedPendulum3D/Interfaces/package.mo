within InvertedPendulum3D;
package Interfaces "Signal connectors"
  annotation(Documentation(info="<html>
<p>Causal real-valued connectors for block inputs and outputs. Give the unit on the
instance, e.g. <code>RealInput Vx(unit=\"V\")</code>.</p>
</html>"));
end Interfaces;
