within InvertedPendulum3D.Interfaces;
connector RealOutput = output Real "Connector of a real-valued output signal";
