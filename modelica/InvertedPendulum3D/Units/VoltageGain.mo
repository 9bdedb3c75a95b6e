within InvertedPendulum3D.Units;
type VoltageGain = Real(final quantity="VoltageGain", final unit="m/(s2.V)") "Acceleration per volt of a motor drive [m/(s2.V)]";
