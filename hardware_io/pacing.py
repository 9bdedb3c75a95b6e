"""The fixed-rate schedule of the bridge's loop and of the virtual rig's: one rule for a
loop that fell behind, and the real-time scheduling class both loops run in when permitted."""
from __future__ import annotations

__all__ = ["CATCH_UP_LIMIT_S", "reschedule", "AUTO_PRIORITY", "RT_TIME_LIMIT_S", "realtime_allowed", "enter_realtime",
           "leave_realtime", "CPU_LATENCY_DEVICE", "hold_cpu_wakeup_latency", "release_cpu_wakeup_latency"]

CATCH_UP_LIMIT_S = 0.05  # [s] further behind the schedule than this, it starts again from now: a burst of
#                          short cycles to catch up would bunch the commands rather than put them on time


def reschedule(deadline: float, now: float) -> float:
    """The next cycle's deadline [s] when ``now`` is past ``deadline``: ``deadline`` (the
    cycles catch up) unless it lies more than :data:`CATCH_UP_LIMIT_S` behind, then ``now``."""
    return now if now - deadline > CATCH_UP_LIMIT_S else deadline


# ---- the real-time class ----
AUTO_PRIORITY = 50
"""The SCHED_FIFO priority ``--realtime-priority auto`` asks for (as Linux's threaded
interrupt handlers; a lower rtprio limit is taken if that is all the user has)."""
RT_TIME_LIMIT_S = 0.2
"""[s] the CPU time a loop in SCHED_FIFO may use without sleeping before the kernel sends it
SIGXCPU (RLIMIT_RTTIME's soft limit): a loop that stopped sleeping would otherwise keep a
core from everything else in the normal class."""


def realtime_allowed(priority: int) -> int:
    """The SCHED_FIFO priority this thread may take, ``priority`` or, if only a lower one is
    permitted, the rtprio limit (``ulimit -r``); 0 if none. Tried and given back at once."""
    import os
    import resource

    if not hasattr(os, "sched_setscheduler") or priority < 1:
        return 0
    limit = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    previous = (os.sched_getscheduler(0), os.sched_getparam(0))
    for candidate in [priority] + ([int(limit)] if 0 < limit < priority else []):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(candidate))
        except PermissionError:
            continue
        os.sched_setscheduler(0, *previous)
        return candidate
    return 0


def enter_realtime(priority: int):
    """This thread into SCHED_FIFO at ``priority``, with RLIMIT_RTTIME's soft limit at
    :data:`RT_TIME_LIMIT_S` (or the lower one already set); returns what
    :func:`leave_realtime` puts back. PermissionError if not permitted."""
    import os
    import resource

    previous = (os.sched_getscheduler(0), os.sched_getparam(0), resource.getrlimit(resource.RLIMIT_RTTIME))
    soft, hard = previous[2]
    limit_us = int(RT_TIME_LIMIT_S * 1e6)
    if hard != resource.RLIM_INFINITY:
        limit_us = min(limit_us, hard)
    if soft == resource.RLIM_INFINITY or soft > limit_us:
        resource.setrlimit(resource.RLIMIT_RTTIME, (limit_us, hard))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        resource.setrlimit(resource.RLIMIT_RTTIME, previous[2])
        raise
    return previous


def leave_realtime(previous) -> None:
    """Undo :func:`enter_realtime` (``previous`` is what it returned)."""
    import os
    import resource

    os.sched_setscheduler(0, previous[0], previous[1])
    resource.setrlimit(resource.RLIMIT_RTTIME, previous[2])


# ---- the CPUs' wake-up latency (PM QoS) ----
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
"""Linux's PM QoS request for the CPUs' wake-up latency: while a process holds it open with
0 written, no CPU enters an idle state it cannot leave at once (in a virtual machine: the
guest polls instead of halting the virtual CPU, whose wake-up by the host took milliseconds
here). Root-only unless a udev rule gives it to a group (docs/bridge.md)."""


def hold_cpu_wakeup_latency():
    """Ask for zero CPU wake-up latency for as long as the returned file stays open (close
    it to release the request); None where that is not permitted or not possible."""
    import os

    try:
        fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
    except OSError:
        return None
    try:
        os.write(fd, (0).to_bytes(4, "little"))  # the request: a signed 32-bit count of microseconds
    except OSError:
        os.close(fd)
        return None
    return fd


def release_cpu_wakeup_latency(fd) -> None:
    """Release :func:`hold_cpu_wakeup_latency`'s request (``fd`` may be None)."""
    import os

    if fd is not None:
        os.close(fd)
