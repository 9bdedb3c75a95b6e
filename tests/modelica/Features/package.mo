package Features "small models of the Modelica feature suite (tests/test_modelica_features.py)"
  type Gear = enumeration(park "parked", slow "half speed", fast "full speed") "a gear selector";
end Features;
