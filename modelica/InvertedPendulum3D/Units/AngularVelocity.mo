within InvertedPendulum3D.Units;
type AngularVelocity = Real(final quantity="AngularVelocity", final unit="rad/s") "Angular velocity [rad/s]";
