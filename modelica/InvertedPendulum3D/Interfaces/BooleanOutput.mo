within InvertedPendulum3D.Interfaces;
connector BooleanOutput = output Boolean "Connector of a Boolean output signal";
