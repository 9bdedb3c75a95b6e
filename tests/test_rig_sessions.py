"""Rig sessions nobody else can take (issue 19): while a bridge commands the rig, another
peer's HELLO is refused and nothing that peer sends reaches the drives.

The drives' voltages are read from the virtual rig itself, every cycle (its ``applied``, or
the tap of tests/rig_tap.py), not from anybody's printout.
"""
from __future__ import annotations

import contextlib
import socket
import subprocess
import threading
import time
from collections import Counter

import pytest

from ip3d.hardware_io import protocol as P
from tests.conftest import ROOT
from tests.test_hardware import IP3D, MARGINS, calibration  # noqa: F401 (a fixture)
from tests.test_hostile_hardware import FMUS, Peer, cycles, nacks, session
from tests.test_hostile_hardware import rig  # noqa: F401 (a fixture: an opened virtual rig the test cycles)

STRAY = (24.0, 24.0)  # what the stray peer asks for [V]


def stray_peer(url: str, stop: threading.Event, sent: list, got: list, signer=None, ports=None) -> None:
    """HELLO, then ENABLE + SET_VOLTAGES(24, 24) every 10 ms until ``stop``: what a second
    host on the rig's network does to take it (``signer``: signing with its own key)."""
    host, port = url[len("udp://"):].rsplit(":", 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    if ports is not None:
        ports.append(sock.getsockname()[1])
    seq = 7000
    try:
        while not stop.is_set():
            for message in ((P.Hello(nonce=seq),) if seq == 7000 else ()) + (P.Enable(1000), P.SetVoltages(*STRAY)):
                sock.sendto(P.encode(message, seq, signer=signer), (host, int(port)))
                sent.append(message)
                seq += 1
            with contextlib.suppress(BlockingIOError):
                while True:
                    frame = P.decode_datagram(sock.recv(65536))
                    got.append(frame.message if frame else None)
            time.sleep(0.01)
    finally:
        sock.close()


@contextlib.contextmanager
def tapped_rig(tmp_path, key_file=None):
    """The virtual rig served in a process of its own (tests/rig_tap.py); yields (endpoints,
    a function returning its tap once it has stopped)."""
    import json
    import signal

    ready, tap, log = tmp_path / "ready.json", tmp_path / "tap.json", tmp_path / "rig.log"
    process = subprocess.Popen([*IP3D[:1], "-m", "tests.rig_tap", str(tap), str(ready),
                                *([str(key_file)] if key_file else [])], cwd=ROOT, stdout=log.open("w"),
                               stderr=subprocess.STDOUT)

    def stopped():
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            process.wait(60)
        return json.loads(tap.read_text())

    try:
        deadline = time.monotonic() + 120
        while not ready.exists():
            assert process.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        yield json.loads(ready.read_text()), stopped
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.mark.parametrize("keyed", [False, True], ids=["no key", "key"])
def test_a_second_peer_cannot_take_the_rig_from_a_running_closed_loop_bridge(calibration, tmp_path, keyed):  # noqa: F811
    """The bridge (``ip3d bridge``, closed loop) and the rig in processes of their own, the
    stray peer in this one; the rig's drives are read every cycle (its tap)."""
    from ip3d.hardware_io.signing import KEY_SIZE, Signer, make_key_file

    key_file = tmp_path / "rig.key" if keyed else None
    if keyed:
        make_key_file(key_file)
    with tapped_rig(tmp_path, key_file) as (endpoints, stopped):
        command = [*IP3D, "bridge", "--rig", endpoints["udp"], "--camera", endpoints["camera"],
                   "--fmu", str(FMUS / "LQRController.fmu"), "--calibration", str(calibration), "--duration", "3",
                   *MARGINS, *(["--key-file", str(key_file)] if keyed else [])]
        process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        stop, sent, got, ports = threading.Event(), [], [], []
        # with a key, the stray peer signs with a key of its own (it cannot know the rig's)
        stray = threading.Thread(target=stray_peer, daemon=True, args=(
            endpoints["udp"], stop, sent, got, Signer(bytes(range(KEY_SIZE))) if keyed else None, ports))
        lines = []
        try:
            for line in process.stdout:  # the stray peer starts with the bridge's loop
                lines.append(line)
                if "bridge: running at" in line and not stray.is_alive():
                    stray.start()
            process.wait(60)
        finally:
            stop.set()
            if process.poll() is None:
                process.kill()
                process.wait()
        output = "".join(lines)
        if stray.ident is not None:
            stray.join(5)
        time.sleep(0.6)  # longer than the bridge's watchdog: the drives stay off after its stop
        tapped = stopped()
    assert ports and len(sent) > 20, output  # the stray peer ran while the bridge did
    stray_address = ["127.0.0.1", ports[0]]
    # what the drives applied, cycle by cycle: voltages only while the session was the
    # bridge's (one peer, not the stray), and none of the stray peer's frames was applied
    owners = {tuple(peer) for peer, volts in tapped["cycles"] if volts != [0.0, 0.0]}
    assert len(owners) == 1 and tuple(stray_address) not in owners, (owners, output)
    (bridge,) = owners
    by_sender = {tuple(peer): Counter(c) for peer, c in tapped["by_sender"]}
    stray_outcomes = by_sender[tuple(stray_address)]
    expected = {"unauthenticated"} if keyed else {"busy", "foreign"}
    assert set(stray_outcomes) == expected, stray_outcomes
    assert sum(stray_outcomes.values()) == len(sent)  # every stray frame arrived, and was refused
    assert by_sender[bridge]["applied"] > 1000, by_sender
    refusals = nacks([m for m in got if m is not None])
    if keyed:
        assert (P.NackReason.AUTH_FAILED, 7000, P.AUTH_BAD_TAG) in refusals, refusals
    else:  # the stray peer is told why, and who holds the rig (the bridge's port)
        assert (P.NackReason.SESSION_BUSY, 7000, bridge[1]) in refusals, refusals
    assert not any(isinstance(m, (P.Telemetry, P.HelloReply)) for m in got)
    assert process.returncode == 0 and "end of the run (3 s)" in output, output  # the bridge kept its rig
    assert "motors at 0 V and disabled (the rig's telemetry confirms it)" in output
    assert tapped["cycles"][-1][1] == [0.0, 0.0]


# ---- the rule, cycle by cycle -------------------------------------------------------

def test_a_hello_of_another_peer_has_no_effect_while_the_owner_is_alive(rig):  # noqa: F811
    owner = session(rig, watchdog_ms=100)
    owner.command(P.SetVoltages(1.0, -1.0), 102)
    cycles(rig)
    stranger = Peer(rig.address)
    stranger.command(P.Hello(nonce=5), 900)
    stranger.command(P.Enable(1000), 901)
    stranger.command(P.SetVoltages(*STRAY), 902)
    cycles(rig)
    assert rig.enabled and rig.applied == (1.0, -1.0) and rig.peer == ("udp", owner.socket.getsockname())
    owner_port = owner.socket.getsockname()[1]
    assert nacks(stranger.messages()) == [(P.NackReason.SESSION_BUSY, 900, owner_port),
                                          (P.NackReason.NO_SESSION, 901, owner_port)]  # one per reason per 10 ms
    assert rig.outcomes["busy"] == 1 and rig.outcomes["foreign"] == 2
    # a disabled session is held too while its owner is heard: a stray DISABLE, then a HELLO
    stranger.command(P.Disable(), 903)
    cycles(rig)
    assert not rig.enabled  # anybody may stop the rig
    stranger.command(P.Hello(nonce=6), 904)
    cycles(rig)
    assert rig.peer == ("udp", owner.socket.getsockname())
    stranger.close()
    owner.close()


def test_a_new_peer_takes_the_rig_after_the_owner_fell_silent_past_its_watchdog(rig):  # noqa: F811
    owner = session(rig, watchdog_ms=100)
    owner.command(P.SetVoltages(2.0, 0.0), 102)
    cycles(rig)
    successor = Peer(rig.address)  # a restarted bridge on the same host: a new port
    for k in range(99):  # 100 ms of silence of the owner: still held
        successor.command(P.Hello(nonce=k), 2000 + k)
        cycles(rig)
        assert rig.peer == ("udp", owner.socket.getsockname()), k
    assert not any(isinstance(m, P.HelloReply) for m in successor.messages())
    cycles(rig, 2)  # past the watchdog: it tripped, the drives are at 0 V
    assert not rig.enabled and rig.applied == (0.0, 0.0) and rig.status & P.STATUS_WATCHDOG
    successor.command(P.Hello(nonce=77), 3000)
    cycles(rig)
    assert rig.peer == ("udp", successor.socket.getsockname())
    assert any(isinstance(m, P.HelloReply) and m.nonce == 77 for m in successor.messages())
    owner.command(P.SetVoltages(5.0, 5.0), 103)  # the old owner, back: no longer its rig
    cycles(rig)
    assert rig.applied == (0.0, 0.0)
    assert (P.NackReason.NO_SESSION, 103, successor.socket.getsockname()[1]) in nacks(owner.messages())
    successor.close()
    owner.close()


def test_the_owner_may_say_hello_again(rig):  # noqa: F811
    owner = session(rig)
    owner.command(P.SetVoltages(2.0, 0.0), 102)
    cycles(rig)
    owner.command(P.Hello(nonce=42), 103)
    cycles(rig)
    assert rig.peer == ("udp", owner.socket.getsockname()) and not rig.enabled and rig.applied == (0.0, 0.0)
    assert any(isinstance(m, P.HelloReply) and m.nonce == 42 for m in owner.messages())
    owner.close()




# ---- what the bridge says ----------------------------------------------------------------

def _open_loop(url, **settings):
    from ip3d.hardware_io.bridge import BridgeConfig

    return BridgeConfig(fmu=None, rig=url, camera=None, voltage_steps=[(0.0, 0.5, 0.0)], realtime_priority=0,
                        **{"duration": 2.0, "watchdog_ms": 250, "telemetry_timeout_s": 0.3, **settings})


def test_a_bridge_refused_by_a_held_session_names_the_holder(fmu_paths):
    from ip3d.hardware_io.bridge import Bridge
    from tests.test_hostile_hardware import running_rig

    lines = []
    with running_rig() as (rig, url):
        host, port = url[len("udp://"):].rsplit(":", 1)
        owner = Peer((host, int(port)))
        stop = threading.Event()

        def keep_commanding():  # a live owner: a command every 10 ms, well within its watchdog
            owner.command(P.Hello(nonce=1), 1)
            seq = 2
            while not stop.is_set():
                owner.command(P.Enable(1000) if seq == 2 else P.SetVoltages(0.25, 0.0), seq)
                seq += 1
                time.sleep(0.01)

        thread = threading.Thread(target=keep_commanding, daemon=True)
        thread.start()
        try:
            time.sleep(0.2)
            code = Bridge(_open_loop(url), echo=lines.append).run()
        finally:
            stop.set()
            thread.join(5)
        owner_port = owner.socket.getsockname()[1]
        history = list(rig.history)
        owner.close()
    text = "\n".join(lines)
    assert code == 1, text
    assert (f"is in the session of another peer (the peer at UDP port {owner_port}) whose commands keep arriving: it "
            "takes a new session once that peer has been silent for its watchdog (10 HELLO refused with "
            "SESSION_BUSY)") in text, text
    assert "this bridge never enabled the drives" in text
    assert (0.5, 0.0) not in history  # the bridge's program never reached the drives


def test_a_bridge_that_loses_its_session_says_only_what_it_knows(fmu_paths):
    from ip3d.hardware_io.bridge import Bridge
    from tests.test_hostile_hardware import running_rig

    lines = []
    with running_rig() as (rig, url):
        bridge = Bridge(_open_loop(url), echo=lines.append)

        def take_the_session():  # as if another peer had taken it (after a stall of the bridge)
            while bridge.state.name != "RUNNING" or rig.applied != (0.5, 0.0):
                time.sleep(0.005)
            rig.peer = ("udp", ("127.0.0.1", 1))

        thread = threading.Thread(target=take_the_session, daemon=True)
        thread.start()
        code = bridge.run()
        thread.join(5)
        time.sleep(0.4)  # past the bridge's watchdog
        enabled, applied = rig.enabled, rig.applied
    text = "\n".join(lines)
    assert code == 1, text
    assert "the rig no longer takes this bridge's commands at t = " in text
    assert "(NACK NO_SESSION of SET_VOLTAGES): its session ended; the rig is in the session of the peer at UDP port 1" \
        in text, text
    # it cannot see the drives any more: it does not claim 0 V
    assert "motors at 0 V" not in text
    assert ("0 V and DISABLE sent, but no telemetry confirmed them within 0.5 s: the drives are no longer under this "
            "bridge's control; the rig is in the session of the peer at UDP port 1; what stops them is the rig's own "
            "watchdog (250 ms after the last command it took) and its e-stop") in text
    assert not enabled and applied == (0.0, 0.0)  # (its DISABLE, obeyed from anyone, did stop them here)
