within InvertedPendulum3D.Units;
type Length = Real(final quantity="Length", final unit="m") "Length [m]";
