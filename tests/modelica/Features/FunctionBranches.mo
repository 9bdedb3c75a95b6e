within Features;
model FunctionBranches "A function's if whose condition is a constant runs only its branch (each sized for its order, MSL's Bessel tables), Streams.error (external ModelicaError) as an assert where it runs, a local assigned in one branch only"
  function error "Modelica.Utilities.Streams.error's declaration"
    input String string "The message";
    external "C" ModelicaError(string);
  end error;
  function coefficients "One coefficient per order"
    input Integer order "1 or 2";
    input Real scale "Scales the coefficients above 1";
    output Real c[order] "The coefficients";
  protected
    Real s "The factor: assigned only when scale > 1";
  algorithm
    if order == 1 then
      c[1] := 1;
    elseif order == 2 then
      c[1] := 1;
      c[2] := 2;
    else
      error("order " + String(order) + " is not 1 or 2");
    end if;
    if scale > 1 then
      s := scale;
      c := s*c;
    end if;
  end coefficients;
  parameter Integer order = 2 "Selects the branch";
  parameter Real scale = 1.5 "Its decay rates: scale c";
  parameter Real c[order] = coefficients(order, scale) "{1.5, 3} at the defaults";
  Real x(start = 1, fixed = true) "Decays at c[2]";
equation
  der(x) = -c[2]*x;
  annotation (experiment(StopTime = 1));
end FunctionBranches;
