within InvertedPendulum3D.Units;
type Velocity = Real(final quantity="Velocity", final unit="m/s") "Linear velocity [m/s]";
