within InvertedPendulum3D.Units;
type AngularAcceleration = Real(final quantity="AngularAcceleration", final unit="rad/s2") "Angular acceleration [rad/s2]";
