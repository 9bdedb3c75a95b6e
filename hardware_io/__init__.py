"""Hardware I/O: the wire protocol of the rig (:mod:`ip3d.hardware_io.protocol`; the camera
stream in :mod:`ip3d.hardware_io.camera_stream`, the examples of ``docs/protocol.md`` from
:mod:`ip3d.hardware_io.protocol_doc`), the links (:mod:`ip3d.hardware_io.transport`), the real-time
bridge that runs a controller FMU against the rig (:mod:`ip3d.hardware_io.bridge`), the virtual
rig (:mod:`ip3d.hardware_io.virtual_rig`), the cycle log and its plot, and the identification of
the cart."""
