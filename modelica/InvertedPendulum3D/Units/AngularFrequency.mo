within InvertedPendulum3D.Units;
type AngularFrequency = Real(final quantity="AngularFrequency", final unit="rad/s") "Angular frequency [rad/s]";
