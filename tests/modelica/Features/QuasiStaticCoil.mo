within Features;
model QuasiStaticCoil "an inductor whose transients a Boolean parameter switches off (as MSL's InductorDC)"
  parameter Boolean quasiStatic = false "no electrical transients if true";
  parameter Real L(unit = "H") = 0.5 "inductance";
  Real v(unit = "V") "voltage drop";
  Real i(unit = "A", start = 0) "current";
equation
  v = if quasiStatic then 0 else L*der(i);
end QuasiStaticCoil;
