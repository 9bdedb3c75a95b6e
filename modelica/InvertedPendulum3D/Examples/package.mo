within InvertedPendulum3D;
package Examples "Closed loops: the rig with each controller, ideal measurements"
  annotation(Documentation(info="<html>
<p>Monolithic closed loops whose trajectories are the reference that the co-simulation
master (separate Rig and controller FMUs) must reproduce.</p>
</html>"));
end Examples;
