within Features;
model BusSignals "an expandable connector (a signal bus, MSL's BusUsage): a declared signal that a source connects and a block reads, and a declared one that nothing connects, which is only potentially present (MLS 9.1.3) and left out of the model"
  connector RealOutput = output Real "a signal out";
  connector RealInput = input Real "a signal in";
  expandable connector Bus "a signal bus"
    Real declared "declared and connected";
    Real unused "declared, connected to nothing";
  end Bus;
  model Ramp "y = k*time"
    parameter Real k = 2 "slope";
    RealOutput y "the ramp";
  equation
    y = k*time;
  end Ramp;
  model Lag "a first-order lag of u"
    parameter Real T = 0.5 "time constant";
    RealInput u "the input";
    RealOutput y(start = 1, fixed = true) "the lag";
  equation
    T*der(y) = u - y;
  end Lag;
  Ramp ramp "onto the bus as its declared signal";
  Lag lag "of the declared signal, from the bus";
  Real twice "the declared signal from the bus, doubled";
  Bus bus;
equation
  connect(ramp.y, bus.declared);
  connect(bus.declared, lag.u);
  twice = 2*bus.declared;
end BusSignals;
