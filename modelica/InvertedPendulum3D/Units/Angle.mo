within InvertedPendulum3D.Units;
type Angle = Real(final quantity="Angle", final unit="rad") "Plane angle [rad]";
