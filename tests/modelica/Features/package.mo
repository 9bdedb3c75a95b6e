package Features "small models of the Modelica feature suite (tests/test_modelica_features.py)"
end Features;
