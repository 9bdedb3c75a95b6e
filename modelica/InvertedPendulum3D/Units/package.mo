within InvertedPendulum3D;
package Units "SI types used by the package (units on every physical quantity)"
  annotation(Documentation(info="<html>
<p>Real types with SI units, declared here because the Modelica Standard Library is not
a dependency of this package.</p>
</html>"));
end Units;
