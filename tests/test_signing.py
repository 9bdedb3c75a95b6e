"""Signed frames on the rig link (docs/protocol.md section 17; issue 19): the test vectors,
the key files, and a rig that refuses unsigned, forged and replayed frames."""
from __future__ import annotations

import hashlib
import hmac
import os
import re
import stat

import pytest

from ip3d.hardware_io import protocol as P
from ip3d.hardware_io.bridge import Bridge, BridgeConfig
from ip3d.hardware_io.protocol_doc import SIGNING_KEY, SIGNING_TIMESTAMP, format_signing_vectors
from ip3d.hardware_io.signing import (KEY_SIZE, TAG_SIZE, KeyFileError, Signer, Verifier, make_key_file, read_key_file)
from ip3d.cli import main
from tests.conftest import ROOT
from tests.test_hostile_hardware import Peer, cycles, make_rig, nacks, running_rig

DOC = ROOT / "docs" / "protocol.md"


def test_the_documented_test_vectors_are_what_the_code_sends():
    section = re.search(r"<!-- signing:begin -->\n(.*)<!-- signing:end -->", DOC.read_text(), re.S)
    assert section and section.group(1) == format_signing_vectors(), \
        "regenerate with: python -m ip3d.hardware_io.protocol_doc signing"


def _hex_block(text: str, label: str) -> bytes:
    """The bytes of the hex block that follows ``label`` in a vector's text."""
    block = text.split(label, 1)[1].split("\n\n", 2)[1]
    return bytes.fromhex(" ".join(block.split()))


def test_every_documented_tag_is_hmac_sha256_truncated():
    """Each vector's tag against Python's hmac/hashlib directly (not the code under test),
    and the frame on the wire decodes to that timestamp and tag."""
    vectors = format_signing_vectors().split("#### ")[1:]
    assert len(vectors) == 3
    for k, text in enumerate(vectors):
        signed = _hex_block(text, "HMAC-SHA256 input")
        full = hmac.new(SIGNING_KEY, signed, hashlib.sha256).digest()
        assert _hex_block(text, "HMAC-SHA256:") == full
        frame_lines = text.split("frame before COBS", 1)[1]
        tag = bytes.fromhex(re.search(r"tag +([0-9a-f ]+)\n", frame_lines).group(1))
        assert tag == full[:TAG_SIZE]
        wire = _hex_block(text, "on the wire")
        frame = P.decode_datagram(wire)
        assert frame is not None and frame.signature.tag == tag
        assert frame.signature.timestamp == SIGNING_TIMESTAMP + k == int.from_bytes(signed[-6:], "little")
        assert Verifier(SIGNING_KEY).check(frame.signature) is None
        assert Verifier(bytes(KEY_SIZE)).check(frame.signature) == "tag"


def test_a_changed_byte_or_an_old_timestamp_fails():
    signer, verifier = Signer(SIGNING_KEY), Verifier(SIGNING_KEY)
    raw = bytearray(P.pack_frame(P.SetVoltages(1.0, 2.0), 7, signer=signer))
    good = P.parse_frame(bytes(raw))
    assert verifier.check(good.signature) is None
    assert verifier.check(good.signature) == "old" and verifier.replayed == 1  # the same frame again
    raw[8] ^= 0x01  # a payload bit, CRC made good again: only the tag can tell
    raw[-2:] = P.crc16(bytes(raw[:-2])).to_bytes(2, "little")
    assert verifier.check(P.parse_frame(bytes(raw)).signature) == "tag" and verifier.bad_tags == 1
    assert verifier.check(None) == "unsigned" and Verifier(None).check(good.signature) == "unexpected"
    later = P.parse_frame(P.pack_frame(P.SetVoltages(1.0, 2.0), 8, signer=signer))
    assert verifier.check(later.signature) is None


# ---- key files ----------------------------------------------------------------------

def test_rig_key_makes_an_owner_only_key_file_and_never_replaces_one(tmp_path, capsys):
    path = tmp_path / "rig.key"
    assert main(["rig-key", str(path)]) == 0
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    key = read_key_file(path)
    assert len(key) == KEY_SIZE and path.read_text() == key.hex() + "\n"
    capsys.readouterr()
    assert main(["rig-key", str(path)]) == 2
    assert f"error: {path} exists: not replaced" in capsys.readouterr().err
    assert read_key_file(path) == key  # untouched


@pytest.mark.parametrize("content, mode, message", [
    ("00" * 32 + "\n", 0o644, "is readable or writable by others (mode 0644): chmod 600"),
    ("abc\n", 0o600, "is not a key file: expected 64 hex digits"),
    (None, None, "cannot read it (No such file or directory)"),
])
def test_bad_key_files_are_refused_with_exit_2(tmp_path, capsys, content, mode, message):
    path = tmp_path / "bad.key"
    if content is not None:
        path.write_text(content)
        os.chmod(path, mode)
    assert main(["rig", "--no-serial", "--no-camera", "--key-file", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"error: --key-file {path}" in err and message in err, err
    assert main(["bridge", "--rig", "udp://127.0.0.1:9", "--voltage-steps", "0:0:0", "--key-file", str(path)]) == 2
    assert "error: --key-file" in capsys.readouterr().err


def test_read_key_file_refuses_a_directory(tmp_path):
    folder = tmp_path / "keys"
    folder.mkdir(mode=0o700)
    with pytest.raises(KeyFileError, match="is not a file|cannot read it"):
        read_key_file(folder)


# ---- the rig with a key ---------------------------------------------------------------

@pytest.fixture()
def keyed(fmu_paths, tmp_path):
    """An opened virtual rig (cart only) with a key; yields (rig, key)."""
    path = tmp_path / "rig.key"
    make_key_file(path)
    rig = make_rig(key_file=path)
    endpoints = rig.open()
    host, port = endpoints["udp"][len("udp://"):].rsplit(":", 1)
    rig.address = (host, int(port))
    yield rig, read_key_file(path)
    rig.close()


class SignedPeer(Peer):
    def __init__(self, address, key):
        super().__init__(address)
        self.signer, self.verifier = Signer(key), Verifier(key)

    def command(self, message, seq: int) -> None:
        self.send(P.encode(message, seq, signer=self.signer))


def test_a_keyed_rig_takes_signed_frames_and_refuses_unsigned_forged_and_replayed_ones(keyed):
    rig, key = keyed
    owner = SignedPeer(rig.address, key)
    owner.command(P.Hello(nonce=1), 10)
    cycles(rig)
    reply = [m for m in owner.messages() if isinstance(m, P.HelloReply)]
    assert reply and rig.peer == ("udp", owner.socket.getsockname())
    recorded = []
    for seq, message in ((11, P.Enable(1000)), (12, P.SetVoltages(1.0, -1.0))):
        recorded.append(P.encode(message, seq, signer=owner.signer))
        owner.send(recorded[-1])
    cycles(rig)
    assert rig.enabled and rig.applied == (1.0, -1.0)
    # the same host, unsigned, forged (another key) and replayed (a recorded frame, a new seq
    # cannot be put in without breaking the tag)
    owner.send(P.encode(P.SetVoltages(20.0, 20.0), 13))
    cycles(rig, 11)  # one NACK per reason per 10 ms
    owner.send(P.encode(P.SetVoltages(21.0, 21.0), 14, signer=Signer(bytes(KEY_SIZE))))
    cycles(rig, 11)
    owner.send(recorded[1])
    cycles(rig)
    assert rig.applied == (1.0, -1.0) and rig.outcomes["unauthenticated"] == 2 and rig.outcomes["replayed"] == 1
    got = owner.messages()
    assert (P.NackReason.AUTH_FAILED, 13, P.AUTH_UNSIGNED) in nacks(got)
    assert (P.NackReason.AUTH_FAILED, 14, P.AUTH_BAD_TAG) in nacks(got)
    assert (P.NackReason.AUTH_FAILED, 12, P.AUTH_OLD) in nacks(got)
    telemetry = [m for m in got if isinstance(m, P.Telemetry)][-1]
    assert (telemetry.rx_auth_errors, telemetry.rx_replayed) == (2, 1)
    # what the rig sends is signed with its key, timestamps increasing
    frames = [P.decode_datagram(d) for d in _raw(owner, rig, P.SetVoltages(1.5, 0.0), 15)]
    assert frames and all(owner.verifier.check(f.signature) is None for f in frames)
    assert rig.applied == (1.5, 0.0)
    # an unsigned DISABLE still stops the drives (stopping never depends on a key), and is counted
    owner.send(P.encode(P.Disable(), 16))
    cycles(rig)
    assert not rig.enabled and rig.applied == (0.0, 0.0) and rig.outcomes["unauthenticated"] == 3
    owner.close()


def _raw(peer, rig, message, seq):
    """Send ``message`` signed, run a cycle, return the datagrams the rig sent back."""
    import contextlib

    peer.command(message, seq)
    cycles(rig)
    got = []
    with contextlib.suppress(BlockingIOError):
        while True:
            got.append(peer.socket.recv(65536))
    return got


def test_an_unsigned_or_forged_hello_neither_opens_nor_takes_a_session(keyed):
    rig, key = keyed
    stranger = Peer(rig.address)
    stranger.command(P.Hello(nonce=1), 1)
    cycles(rig)
    assert rig.peer is None and rig.outcomes["unauthenticated"] == 1
    cycles(rig, 11)  # one NACK per reason per 10 ms
    forger = SignedPeer(rig.address, bytes(KEY_SIZE))
    forger.command(P.Hello(nonce=2), 2)
    cycles(rig)
    assert rig.peer is None and rig.outcomes["unauthenticated"] == 2
    assert (P.NackReason.AUTH_FAILED, 2, P.AUTH_BAD_TAG) in nacks(
        [P.parse_frame(P.cobs_decode(d[:-1])).message for d in _drain(forger)])
    stranger.close()
    forger.close()


def _drain(peer):
    import contextlib

    got = []
    with contextlib.suppress(BlockingIOError):
        while True:
            got.append(peer.socket.recv(65536))
    return got


# ---- the bridge: a key mismatch is refused, and says so ---------------------------------

def _open_loop(url, key_file=None):
    return BridgeConfig(fmu=None, rig=url, camera=None, duration=0.5, voltage_steps=[(0.0, 0.5, 0.0)],
                        watchdog_ms=250, telemetry_timeout_s=0.3, realtime_priority=0, key_file=key_file)


@pytest.mark.parametrize("rig_key, bridge_key, message", [
    ("a", "b", "key mismatch: the rig's frames do not verify with --key-file"),
    ("a", None, "the rig signs its frames and this bridge has no key: give --key-file with the rig's key"),
    (None, "b", "the rig does not sign its frames: it has no key, but --key-file"),
])
def test_a_key_mismatch_is_refused_with_a_message_that_says_so(fmu_paths, tmp_path, rig_key, bridge_key, message):
    keys = {}
    for name in {rig_key, bridge_key} - {None}:
        keys[name] = tmp_path / f"{name}.key"
        make_key_file(keys[name])
    lines = []
    with running_rig(key_file=keys.get(rig_key)) as (rig, url):
        code = Bridge(_open_loop(url, keys.get(bridge_key)), echo=lines.append).run()
        history = list(rig.history)
        released = rig.released
    text = "\n".join(lines)
    assert code == 1 and message in text, text
    assert "this bridge never enabled the drives" in text
    assert not released and max(abs(v) for pair in history for v in pair) == 0.0


def test_the_bridge_and_the_rig_with_the_same_key_run(fmu_paths, tmp_path):
    path = tmp_path / "rig.key"
    make_key_file(path)
    lines = []
    with running_rig(key_file=path) as (rig, url):
        code = Bridge(_open_loop(url, path), echo=lines.append).run()
        history = list(rig.history)
        outcomes = rig.outcomes.copy()
    text = "\n".join(lines)
    assert code == 0 and "frames signed" in text and "motors at 0 V and disabled (the rig's telemetry confirms" in text, text
    assert (0.5, 0.0) in history
    assert outcomes["applied"] > 100 and not outcomes["unauthenticated"] and not outcomes["replayed"], outcomes
