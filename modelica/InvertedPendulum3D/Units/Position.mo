within InvertedPendulum3D.Units;
type Position = Real(final quantity="Length", final unit="m") "Position in the table frame [m]";
