"""The bridge's steps and named timeouts (ip3d.hardware_io.bridge): what each step does when the
rig does not answer or goes silent, and the state a run ends in."""
from __future__ import annotations

import socket
import time

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.bridge import HELLO_ATTEMPTS, Bridge, BridgeConfig, BridgeState
from tests.test_hostile_hardware import running_rig


def open_loop(url: str, **settings) -> BridgeConfig:
    return BridgeConfig(fmu=None, rig=url, camera=None, voltage_steps=[(0.0, 1.0, 0.0)], **settings)


def test_a_rig_that_never_answers_gets_the_named_number_of_hellos(fmu_paths):
    # (fmu_paths: the open loop's drive limit is the built Rig FMU's V_max)
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    silent.setblocking(False)
    lines = []
    try:
        bridge = Bridge(open_loop(f"udp://127.0.0.1:{silent.getsockname()[1]}", duration=1.0), echo=lines.append)
        code = bridge.run()
        time.sleep(0.05)
        received = []
        while True:
            try:
                received.append(P.decode_datagram(silent.recv(65536)))
            except BlockingIOError:
                break
    finally:
        silent.close()
    text = "\n".join(lines)
    assert code == 1 and "no answer from the rig at udp://127.0.0.1:" in text and f"({HELLO_ATTEMPTS} HELLO sent)" in text
    hellos = [f for f in received if f is not None and isinstance(f.message, P.Hello)]
    assert len(hellos) == HELLO_ATTEMPTS == len(received)  # never enabled: no ENABLE, no DISABLE either
    assert bridge.state is BridgeState.STOPPED


def test_telemetry_that_stops_right_after_enable_stops_the_bridge(fmu_paths):
    # the rig goes silent from its first ENABLE on: the only telemetry showing the drives
    # enabled is the one the bridge waits for in its enable step
    lines = []
    with running_rig(silence=(0.0, 30.0)) as (rig, url):
        bridge = Bridge(open_loop(url, duration=5.0, telemetry_timeout_s=0.2, watchdog_ms=250), echo=lines.append)
        code = bridge.run()
        released = rig.released
    text = "\n".join(lines)
    assert released and "bridge: running at 1000 Hz" in text, text
    assert code == 1 and "no telemetry for" in text and "end of the run" not in text, text
    # the rig is silent: the bridge cannot know the drives are off, and does not say so (issue 19)
    assert "motors at 0 V" not in text and bridge.state is BridgeState.STOPPED
    assert ("0 V and DISABLE sent, but no telemetry confirmed them within 0.5 s: the drives are no longer under "
            "this bridge's control; what stops them is the rig's own watchdog (250 ms after the last command it "
            "took) and its e-stop") in text
