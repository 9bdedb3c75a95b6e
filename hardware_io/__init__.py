"""Hardware I/O: the wire protocol of the rig (:mod:`hardware_io.protocol`; the camera
stream in :mod:`hardware_io.camera_stream`, the examples of ``docs/protocol.md`` from
:mod:`hardware_io.protocol_doc`), the links (:mod:`hardware_io.transport`), the real-time
bridge that runs a controller FMU against the rig (:mod:`hardware_io.bridge`), the virtual
rig (:mod:`hardware_io.virtual_rig`), the cycle log and its plot, and the identification of
the cart."""
