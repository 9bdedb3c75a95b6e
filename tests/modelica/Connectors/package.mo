within;
package Connectors "Acausal component models: electric pins and translational/rotational flanges with flow variables (tests of ip3d.fmus.connectors)"
  connector Pin "Electric pin"
    Real v(unit = "V") "Potential";
    flow Real i(unit = "A") "Current into the pin";
  end Pin;

  connector Flange "Translational flange"
    Real s(unit = "m") "Position";
    flow Real f(unit = "N") "Force into the flange";
  end Flange;

  connector RotFlange "Rotational flange"
    Real phi(unit = "rad") "Angle";
    flow Real tau(unit = "N.m") "Torque into the flange";
  end RotFlange;

  connector FluidPort "A stream connector (refused)"
    Real p(unit = "Pa") "Pressure";
    flow Real m_flow(unit = "kg/s") "Mass flow into the port";
    stream Real h_outflow(unit = "J/kg") "Specific enthalpy of outflowing fluid";
  end FluidPort;

  partial model OnePort "Two pins, the voltage across and the current through"
    Pin p "Positive pin";
    Pin n "Negative pin";
    Real v(unit = "V") "Voltage p.v - n.v";
    Real i(unit = "A") "Current from p to n";
  equation
    v = p.v - n.v;
    0 = p.i + n.i;
    i = p.i;
  end OnePort;

  model Resistor "Ideal resistor"
    extends OnePort;
    parameter Real R(unit = "Ohm") = 1 "Resistance";
  equation
    v = R * i;
  end Resistor;

  model Capacitor "Ideal capacitor"
    extends OnePort(v(start = 0, fixed = true));
    parameter Real C(unit = "F") = 1 "Capacitance";
  equation
    i = C * der(v);
  end Capacitor;

  model Inductor "Ideal inductor"
    extends OnePort(i(start = 0, fixed = true));
    parameter Real L(unit = "H") = 1 "Inductance";
  equation
    L * der(i) = v;
  end Inductor;

  model ConstantVoltage "Ideal voltage source"
    extends OnePort;
    parameter Real V(unit = "V") = 1 "Voltage";
  equation
    v = V;
  end ConstantVoltage;

  model Ground "Zero potential"
    Pin p "Grounded pin";
  equation
    p.v = 0;
  end Ground;

  model EMF "Electromotive force: current to torque, speed to voltage"
    parameter Real k(unit = "N.m/A") = 1 "Transformation coefficient";
    Pin p "Positive pin";
    Pin n "Negative pin";
    RotFlange flange "Shaft";
    Real v(unit = "V") "Voltage";
    Real i(unit = "A") "Current";
    Real w(unit = "rad/s") "Shaft speed";
  equation
    v = p.v - n.v;
    0 = p.i + n.i;
    i = p.i;
    w = der(flange.phi);
    k * w = v;
    flange.tau = -k * i;
  end EMF;

  model Inertia "Rotational inertia"
    parameter Real J(unit = "kg.m2") = 1 "Moment of inertia";
    RotFlange flange_a "Left flange";
    RotFlange flange_b "Right flange";
    Real phi(unit = "rad", start = 0, fixed = true) "Angle";
    Real w(unit = "rad/s", start = 0, fixed = true) "Speed";
  equation
    phi = flange_a.phi;
    phi = flange_b.phi;
    w = der(phi);
    J * der(w) = flange_a.tau + flange_b.tau;
  end Inertia;

  model RotDamper "Linear rotational damper to the housing"
    parameter Real d(unit = "N.m.s/rad") = 1 "Damping constant";
    RotFlange flange "Flange";
  equation
    flange.tau = d * der(flange.phi);
  end RotDamper;

  model Mass "Sliding mass"
    parameter Real m(unit = "kg") = 1 "Mass";
    Flange flange_a "Left flange";
    Flange flange_b "Right flange";
    Real s(unit = "m", start = 1, fixed = true) "Position";
    Real v(unit = "m/s", start = 0, fixed = true) "Velocity";
  equation
    s = flange_a.s;
    s = flange_b.s;
    v = der(s);
    m * der(v) = flange_a.f + flange_b.f;
  end Mass;

  model Spring "Linear spring"
    parameter Real c(unit = "N/m") = 1 "Stiffness";
    Flange flange_a "Left flange";
    Flange flange_b "Right flange";
    Real f(unit = "N") "Force from a to b";
  equation
    f = c * (flange_b.s - flange_a.s);
    flange_b.f = f;
    flange_a.f = -f;
  end Spring;

  model Damper "Linear damper"
    parameter Real d(unit = "N.s/m") = 1 "Damping";
    Flange flange_a "Left flange";
    Flange flange_b "Right flange";
    Real f(unit = "N") "Force from a to b";
  equation
    f = d * (der(flange_b.s) - der(flange_a.s));
    flange_b.f = f;
    flange_a.f = -f;
  end Damper;

  model Fixed "Flange fixed at s0"
    parameter Real s0(unit = "m") = 0 "Position";
    Flange flange "Fixed flange";
  equation
    flange.s = s0;
  end Fixed;

  model RCBridge "A voltage source charging a capacitor through a Wheatstone bridge of resistors (a linear algebraic loop)"
    ConstantVoltage source(V = 3);
    Resistor r1(R = 1);
    Resistor r2(R = 2);
    Resistor r3(R = 3);
    Resistor r4(R = 4);
    Resistor r5(R = 5) "The bridge";
    Capacitor cap(C = 0.1);
    Ground ground;
  equation
    connect(source.p, r1.p);
    connect(source.p, r2.p);
    connect(r1.n, r3.p);
    connect(r2.n, r4.p);
    connect(r1.n, r5.p);
    connect(r2.n, r5.n);
    connect(r3.n, cap.p);
    connect(r4.n, cap.p);
    connect(cap.n, ground.p);
    connect(source.n, ground.p);
    annotation(experiment(StopTime = 2));
  end RCBridge;

  model MassSpringDamper "A mass between a spring and a damper, both to fixed points, released from s = 1"
    Fixed left(s0 = 0);
    Spring spring(c = 4);
    Mass mass(m = 0.5);
    Damper damper(d = 0.6);
    Fixed right(s0 = 2);
  equation
    connect(left.flange, spring.flange_a);
    connect(spring.flange_b, mass.flange_a);
    connect(mass.flange_b, damper.flange_a);
    connect(damper.flange_b, right.flange);
    annotation(experiment(StopTime = 5));
  end MassSpringDamper;

  model DCMotor "A DC motor on a constant voltage: armature resistance and inductance, EMF, rotor inertia, viscous friction"
    ConstantVoltage source(V = 12);
    Resistor armature(R = 0.5);
    Inductor inductance(L = 0.01);
    EMF emf(k = 0.05);
    Inertia rotor(J = 2e-4);
    RotDamper friction(d = 1e-4);
    Ground ground;
  equation
    connect(source.p, armature.p);
    connect(armature.n, inductance.p);
    connect(inductance.n, emf.p);
    connect(emf.n, source.n);
    connect(source.n, ground.p);
    connect(emf.flange, rotor.flange_a);
    connect(rotor.flange_b, friction.flange);
    annotation(experiment(StopTime = 0.5));
  end DCMotor;

  model TorqueSource "A constant torque on a flange"
    parameter Real tau(unit = "N.m") = 1 "Torque";
    RotFlange flange "Driven flange";
  equation
    flange.tau = -tau;
  end TorqueSource;

  model RigidInertias "A torque on two rigidly coupled inertias, both with fixed start values (a high-index DAE as written)"
    TorqueSource torque(tau = 3);
    Inertia a(J = 1);
    Inertia b(J = 2);
  equation
    connect(torque.flange, a.flange_a);
    connect(a.flange_b, b.flange_a);
    annotation(experiment(StopTime = 1));
  end RigidInertias;

  model HeldMass "A mass with a fixed start position held by a fixed flange elsewhere: a constraint on a state (refused)"
    Mass mass(s(start = 1));
    Fixed wall(s0 = 0);
  equation
    connect(mass.flange_a, wall.flange);
  end HeldMass;

  model StreamPort "A model with a stream connector (refused)"
    FluidPort port;
  equation
    port.p = 1;
    port.h_outflow = 0;
  end StreamPort;
end Connectors;
