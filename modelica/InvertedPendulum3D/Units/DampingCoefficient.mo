within InvertedPendulum3D.Units;
type DampingCoefficient = Real(final quantity="DampingCoefficient", final unit="1/s") "Inverse time constant of a first-order velocity response [1/s]";
