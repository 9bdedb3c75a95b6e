"""The real-time class of the bridge's and the rig's loops (ip3d.hardware_io.pacing, --realtime-priority)."""
from __future__ import annotations

import os
import resource
import signal
import time

import pytest

from ip3d.hardware_io import pacing
from ip3d.hardware_io.bridge import Bridge, BridgeConfig, BridgeStop
from ip3d.hardware_io.options import OptionError
from ip3d.hardware_io.virtual_rig import RigConfig

LINUX = hasattr(os, "sched_setscheduler")
ROOT = LINUX and os.geteuid() == 0


def _in_child(work) -> str:
    """``work()`` in a forked child (its scheduling class and limits die with it); its result."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            result = str(work())
        except BaseException as error:  # noqa: BLE001 - reported to the parent
            result = f"{type(error).__name__}: {error}"
        os.write(write, result.encode())
        os._exit(0)
    os.close(write)
    os.waitpid(pid, 0)
    with os.fdopen(read) as pipe:
        return pipe.read()


def _as_nobody(work):
    def run():
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
        os.setgid(65534)
        os.setuid(65534)
        return work()
    return run


@pytest.mark.skipif(not ROOT, reason="needs root to drop to an unprivileged user in a child")
def test_without_permission_none_is_allowed_and_the_class_is_unchanged():
    def work():
        return pacing.realtime_allowed(50), os.sched_getscheduler(0) == os.SCHED_OTHER
    assert _in_child(_as_nobody(work)) == "(0, True)"


@pytest.mark.skipif(not ROOT, reason="needs root to set an rtprio limit below the request")
def test_an_rtprio_limit_below_the_request_is_taken():
    def work():
        try:
            resource.setrlimit(resource.RLIMIT_RTPRIO, (20, 20))
        except ValueError:  # raising the hard limit needs CAP_SYS_RESOURCE, which a container may lack
            return "cannot set"
        os.setgid(65534)
        os.setuid(65534)
        return pacing.realtime_allowed(50)
    result = _in_child(work)
    if result == "cannot set":
        pytest.skip("this process may not raise RLIMIT_RTPRIO (no CAP_SYS_RESOURCE)")
    assert result == "20"


@pytest.mark.skipif(not ROOT, reason="needs permission for SCHED_FIFO")
def test_enter_and_leave_give_everything_back():
    def work():
        before = (os.sched_getscheduler(0), resource.getrlimit(resource.RLIMIT_RTTIME))
        previous = pacing.enter_realtime(pacing.realtime_allowed(50))
        inside = (os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority,
                  resource.getrlimit(resource.RLIMIT_RTTIME)[0])
        pacing.leave_realtime(previous)
        after = (os.sched_getscheduler(0), resource.getrlimit(resource.RLIMIT_RTTIME))
        return inside, before == after
    assert _in_child(work) == f"((True, 50, {int(pacing.RT_TIME_LIMIT_S * 1e6)}), True)"


@pytest.mark.skipif(not ROOT, reason="needs permission for SCHED_FIFO")
def test_a_loop_that_stops_sleeping_in_fifo_gets_sigxcpu():
    def work():
        caught = []
        signal.signal(signal.SIGXCPU, lambda *_: caught.append(time.monotonic()))
        pacing.enter_realtime(pacing.realtime_allowed(50))
        began = time.monotonic()
        while not caught and time.monotonic() - began < 3 * pacing.RT_TIME_LIMIT_S:
            pass  # busy: no blocking call, so RLIMIT_RTTIME runs out
        return round(caught[0] - began, 1) if caught else "no SIGXCPU"
    assert _in_child(work) == str(round(pacing.RT_TIME_LIMIT_S, 1))


def _plan(monkeypatch, requested, allowed):
    import ip3d.hardware_io.bridge as bridge

    monkeypatch.setattr(bridge, "realtime_allowed", lambda priority: min(priority, allowed))
    said = []
    b = Bridge(BridgeConfig(fmu=None, rig="udp://127.0.0.1:9100", camera=None, realtime_priority=requested),
               echo=said.append)
    b._plan_realtime()
    return b.realtime, said


def test_auto_takes_fifo_where_permitted_and_says_the_normal_class_otherwise(monkeypatch):
    assert _plan(monkeypatch, "auto", 99) == (50, ["bridge: control loop in SCHED_FIFO at priority 50 (auto)"])
    priority, said = _plan(monkeypatch, "auto", 0)
    assert priority == 0 and "normal scheduling class: SCHED_FIFO is not permitted" in said[0]
    assert _plan(monkeypatch, 0, 99) == (0, [])


def test_an_explicit_priority_that_is_not_permitted_stops_the_run(monkeypatch):
    with pytest.raises(BridgeStop, match="--realtime-priority 60: not permitted"):
        _plan(monkeypatch, 60, 20)


@pytest.mark.parametrize("value", ["fast", 100, -1, 1.5, True])
def test_bad_priorities_are_refused_by_both_configs(value):
    with pytest.raises(OptionError, match="--realtime-priority must be"):
        BridgeConfig(fmu=None, rig="udp://127.0.0.1:9100", camera=None, realtime_priority=value,
                     voltage_steps=[(0.0, 0.0, 0.0)], v_max=1.0).check()
    with pytest.raises(OptionError, match="--realtime-priority must be"):
        RigConfig(realtime_priority=value).check()


def test_the_rig_and_the_bridge_have_one_default():
    assert BridgeConfig.realtime_priority == RigConfig.realtime_priority == "auto"


def _cpu_latency_now() -> int:
    with open(pacing.CPU_LATENCY_DEVICE, "rb") as device:  # the aggregated request of every holder
        return int.from_bytes(device.read(4), "little", signed=True)


@pytest.mark.skipif(not (ROOT and os.path.exists(pacing.CPU_LATENCY_DEVICE)), reason="needs root and PM QoS")
def test_the_wakeup_latency_request_holds_while_open_and_is_refused_to_others():
    def work():
        before = _cpu_latency_now()
        request = pacing.hold_cpu_wakeup_latency()
        held = _cpu_latency_now()
        pacing.release_cpu_wakeup_latency(request)
        return request is not None, held, _cpu_latency_now() == before
    assert _in_child(work) == "(True, 0, True)"
    assert _in_child(_as_nobody(pacing.hold_cpu_wakeup_latency)) == "None"
