"""The fixed-rate schedule of the bridge's loop and of the virtual rig's: one rule for a
loop that fell behind."""
from __future__ import annotations

__all__ = ["CATCH_UP_LIMIT_S", "reschedule", "SLICE_RANGE_US", "set_time_slice"]

CATCH_UP_LIMIT_S = 0.05  # [s] further behind the schedule than this, it starts again from now: a burst of
#                          short cycles to catch up would bunch the commands rather than put them on time


def reschedule(deadline: float, now: float) -> float:
    """The next cycle's deadline [s] when ``now`` is past ``deadline``: ``deadline`` (the
    cycles catch up) unless it lies more than :data:`CATCH_UP_LIMIT_S` behind, then ``now``."""
    return now if now - deadline > CATCH_UP_LIMIT_S else deadline


# ---- the scheduler's time slice (Linux >= 6.12, EEVDF) ----
SCHED_SETATTR = {"x86_64": 314, "aarch64": 274, "armv7l": 380, "riscv64": 274}
"""The ``sched_setattr`` system call's number per machine (``platform.machine()``)."""
SLICE_RANGE_US = (100, 100_000)
"""[us] the slices the kernel accepts (it clamps a request to this range)."""


def set_time_slice(microseconds: int | None) -> str:
    """Ask the fair scheduler for a time slice of ``microseconds`` for this thread
    (``None``: the kernel's default again); returns what happened, for the log.

    With the EEVDF scheduler (Linux 6.12 and later) a task with a shorter slice gets an
    earlier virtual deadline, so when it wakes it preempts a task that is in a long burst
    (the virtual rig rendering a frame, a compiler, a CPU hog) instead of waiting for that
    task's slice to end: a fixed-rate loop that sleeps most of each cycle wakes on time.
    No privilege is needed (unlike SCHED_FIFO). The nice value and the scheduling class are
    kept; a thread in a real-time class is left alone. Elsewhere (another OS, an older
    kernel that ignores the slice) nothing changes and the text says so.
    """
    import ctypes
    import os
    import platform
    import struct

    if microseconds is not None and not SLICE_RANGE_US[0] <= microseconds <= SLICE_RANGE_US[1]:
        raise ValueError(f"time slice {microseconds} us outside {SLICE_RANGE_US[0]}..{SLICE_RANGE_US[1]} us")
    number = SCHED_SETATTR.get(platform.machine())
    if number is None or not hasattr(os, "sched_getscheduler"):
        return f"time slice unchanged: no sched_setattr on {platform.system()} {platform.machine()}"
    if os.sched_getscheduler(0) not in (os.SCHED_OTHER, getattr(os, "SCHED_BATCH", -1)):
        return "time slice unchanged: the thread is in a real-time class"
    policy, nice = os.sched_getscheduler(0), os.getpriority(os.PRIO_PROCESS, 0)
    # struct sched_attr (SCHED_ATTR_SIZE_VER0): size, policy, flags, nice, priority, runtime, deadline, period
    attr = ctypes.create_string_buffer(struct.pack("IIQiIQQQ", 48, policy, 0, nice, 0,
                                                   (microseconds or 0) * 1000, 0, 0))
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.syscall(number, 0, attr, 0) != 0:
        return f"time slice unchanged: sched_setattr failed ({os.strerror(ctypes.get_errno())})"
    if microseconds is None:
        return "time slice: the kernel's default"
    try:
        with open(f"/proc/self/task/{threading_id()}/sched") as status:
            granted = next((int(line.split(":")[1]) for line in status if line.startswith("se.slice")), None)
    except OSError:
        granted = None
    if granted is None:
        return f"time slice of {microseconds} us asked for (the kernel does not report it)"
    return f"time slice {granted / 1000:g} us (asked for {microseconds} us)"


def threading_id() -> int:
    """The kernel's id of the calling thread (``/proc/self/task/ID``)."""
    import threading

    return threading.get_native_id()
