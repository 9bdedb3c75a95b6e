within InvertedPendulum3D.Interfaces;
connector RealInput = input Real "Connector of a real-valued input signal";
