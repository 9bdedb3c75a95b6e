within InvertedPendulum3D.Units;
type Voltage = Real(final quantity="ElectricPotential", final unit="V") "Electric potential [V]";
