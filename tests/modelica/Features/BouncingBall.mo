within Features;
model BouncingBall "a ball bouncing on the floor"
  parameter Real e = 0.8 "coefficient of restitution";
  parameter Real g = 9.81 "gravity";
  Real h(start = 1, fixed = true) "height";
  Real v(start = 0, fixed = true) "velocity";
  output Integer bounces(start = 0) "number of impacts";
equation
  der(h) = v;
  der(v) = -g;
  when h <= 0 then
    reinit(v, -e*pre(v));
    bounces = pre(bounces) + 1;
  end when;
  annotation(experiment(StopTime = 3, Tolerance = 1e-10));
end BouncingBall;
