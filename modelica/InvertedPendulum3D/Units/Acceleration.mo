within InvertedPendulum3D.Units;
type Acceleration = Real(final quantity="Acceleration", final unit="m/s2") "Linear acceleration [m/s2]";
