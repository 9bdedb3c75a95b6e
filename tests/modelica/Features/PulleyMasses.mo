within Features;
model PulleyMasses "three masses on springs joined by an ideal movable pulley, a.s + b.s = 2 c.s (a constraint between three positions: index 3, index reduction); a constant force on m1"
  connector Flange "a translational flange"
    Real s "position";
    flow Real f "force into the component";
  end Flange;
  model Mass
    parameter Real m = 1;
    Flange flange;
    Real s(start = 0) "position";
    Real v(start = 0) "velocity";
  equation
    s = flange.s;
    v = der(s);
    m*der(v) = flange.f;
  end Mass;
  model Spring "a linear spring to a fixed point at s = 0"
    parameter Real k = 1;
    Flange flange;
  equation
    flange.f = k*flange.s;
  end Spring;
  model Pulley "an ideal movable pulley: the rope's ends a and b, the axle c"
    Flange a;
    Flange b;
    Flange c;
  equation
    a.s + b.s = 2*c.s;
    a.f = b.f;
    c.f = -2*a.f;
  end Pulley;
  model Force "a constant force on its flange"
    parameter Real F = 1;
    Flange flange;
  equation
    flange.f = -F;
  end Force;
  Mass m1(m = 1, s(start = 0.1, fixed = true), v(fixed = true));
  Mass m2(m = 2, s(start = -0.2, fixed = true), v(fixed = true));
  Mass m3(m = 0.5);
  Spring k1(k = 3);
  Spring k2(k = 1);
  Spring k3(k = 5);
  Pulley pulley;
  Force force(F = 2);
equation
  connect(m1.flange, k1.flange);
  connect(m2.flange, k2.flange);
  connect(m3.flange, k3.flange);
  connect(pulley.a, m1.flange);
  connect(pulley.b, m2.flange);
  connect(pulley.c, m3.flange);
  connect(force.flange, m1.flange);
end PulleyMasses;
