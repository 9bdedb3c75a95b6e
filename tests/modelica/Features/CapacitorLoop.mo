within Features;
model CapacitorLoop "capacitor loops (a high-index DAE: index reduction): c1 across an ideal sine source; behind a resistor c4 in parallel with c2 and c3 in series"
  connector Pin "an electrical pin"
    Real v "potential";
    flow Real i "current into the component";
  end Pin;
  partial model OnePort "two pins, the voltage across and the current through"
    Pin p;
    Pin n;
    Real v "p.v - n.v";
    Real i "current from p to n";
  equation
    v = p.v - n.v;
    0 = p.i + n.i;
    i = p.i;
  end OnePort;
  model Capacitor
    extends OnePort(v(start = 0));
    parameter Real C = 1;
  equation
    i = C*der(v);
  end Capacitor;
  model Resistor
    extends OnePort;
    parameter Real R = 1;
  equation
    v = R*i;
  end Resistor;
  model SineVoltage
    extends OnePort;
    parameter Real A = 1 "amplitude";
    parameter Real w = 1 "angular frequency";
  equation
    v = A*sin(w*time);
  end SineVoltage;
  model Ground
    Pin p;
  equation
    p.v = 0;
  end Ground;
  SineVoltage source(A = 2, w = 3);
  Capacitor c1(C = 0.5) "across the source: its voltage is the source's";
  Resistor r(R = 2);
  Capacitor c2(C = 0.2, v(fixed = true)) "in series with c3";
  Capacitor c3(C = 0.6);
  Capacitor c4(C = 0.15, v(fixed = true)) "in parallel with c2 and c3";
  Ground ground;
equation
  connect(source.p, c1.p);
  connect(source.n, ground.p);
  connect(c1.n, ground.p);
  connect(source.p, r.p);
  connect(r.n, c2.p);
  connect(c2.n, c3.p);
  connect(c3.n, ground.p);
  connect(r.n, c4.p);
  connect(c4.n, ground.p);
end CapacitorLoop;
