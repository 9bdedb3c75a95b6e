within InvertedPendulum3D.Units;
type Time = Real(final quantity="Time", final unit="s") "Time [s]";
