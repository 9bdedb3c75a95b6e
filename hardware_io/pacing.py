"""The fixed-rate schedule of the bridge's loop and of the virtual rig's: one rule for a
loop that fell behind."""
from __future__ import annotations

__all__ = ["CATCH_UP_LIMIT_S", "reschedule"]

CATCH_UP_LIMIT_S = 0.05  # [s] further behind the schedule than this, it starts again from now: a burst of
#                          short cycles to catch up would bunch the commands rather than put them on time


def reschedule(deadline: float, now: float) -> float:
    """The next cycle's deadline [s] when ``now`` is past ``deadline``: ``deadline`` (the
    cycles catch up) unless it lies more than :data:`CATCH_UP_LIMIT_S` behind, then ``now``."""
    return now if now - deadline > CATCH_UP_LIMIT_S else deadline
