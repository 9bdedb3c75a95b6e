"""The loop's scheduler time slice (hardware_io.pacing.set_time_slice, --time-slice-us)."""
from __future__ import annotations

import os
import platform
import threading

import pytest

from hardware_io.bridge import BridgeConfig
from hardware_io.virtual_rig import RigConfig
from hardware_io.options import OptionError
from hardware_io.pacing import set_time_slice


def _slice_ns() -> int | None:
    try:
        with open(f"/proc/self/task/{threading.get_native_id()}/sched") as status:
            return next((int(line.split(":")[1]) for line in status if line.startswith("se.slice")), None)
    except OSError:
        return None


def _kernel_has_custom_slices() -> bool:
    release = platform.release().split(".")
    try:
        return platform.system() == "Linux" and (int(release[0]), int(release[1].split("-")[0])) >= (6, 12)
    except (IndexError, ValueError):
        return False


@pytest.mark.skipif(not _kernel_has_custom_slices() or _slice_ns() is None,
                    reason="needs Linux >= 6.12 (EEVDF custom slices) with /proc/self/task/*/sched")
def test_the_slice_is_granted_and_given_back_keeping_the_nice_value():
    def run(result):  # in a thread of its own: the test process's slice stays as it was
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 3)
        default = _slice_ns()
        said = set_time_slice(250)
        granted = _slice_ns()
        nice = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
        set_time_slice(None)
        result.update(default=default, said=said, granted=granted, nice=nice, back=_slice_ns())

    result: dict = {}
    thread = threading.Thread(target=run, args=(result,))
    thread.start()
    thread.join()
    assert result["granted"] == 250_000, result
    assert "250 us" in result["said"]
    assert result["nice"] == 3  # sched_setattr would have reset it to 0 had the call not carried it
    assert result["back"] == result["default"] != 250_000


@pytest.mark.parametrize("value", [5, 100_001, -1, 1.5, True])
def test_out_of_range_slices_are_refused(value):
    if isinstance(value, int) and not isinstance(value, bool):
        with pytest.raises(ValueError, match="outside 100..100000"):
            set_time_slice(value)
    config = BridgeConfig(fmu=None, rig="udp://127.0.0.1:9100", camera=None, time_slice_us=value,
                          voltage_steps=[(0.0, 0.0, 0.0)], v_max=1.0)
    with pytest.raises(OptionError, match="--time-slice-us must be 0"):
        config.check()


def test_zero_and_the_default_pass_the_check():
    assert BridgeConfig.time_slice_us == 0
    for value in (0, 100, 100_000):
        BridgeConfig(fmu=None, rig="udp://127.0.0.1:9100", camera=None, time_slice_us=value,
                     voltage_steps=[(0.0, 0.0, 0.0)], v_max=1.0).check()


def test_the_rig_checks_its_slice_with_the_same_rule():
    assert RigConfig.time_slice_us == 0
    with pytest.raises(OptionError, match="--time-slice-us must be 0"):
        RigConfig(time_slice_us=50).check()
    RigConfig(time_slice_us=100).check()


def test_the_rig_and_the_bridge_have_one_default():
    assert BridgeConfig.time_slice_us == RigConfig.time_slice_us
