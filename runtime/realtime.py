"""Real-time scheduling for a periodic thread (Linux's SCHED_FIFO).

A thread that must start every half millisecond loses its deadline whenever it wakes on a core
another process holds: the kernel's fair scheduler lets that process finish its slice first
(milliseconds). Under SCHED_FIFO the woken thread runs at once. The kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % of each second by default) still leaves the rest
of the machine some time should such a thread ever run without sleeping.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger("hcnav.realtime")


def request_realtime(priority: int) -> int:
    """Put the calling thread under SCHED_FIFO at ``priority`` (1-99).

    Returns the priority granted, or 0 when the kernel refused (no root, CAP_SYS_NICE or rtprio
    limit) or the platform has no SCHED_FIFO; a refusal is logged once, as a warning, and the
    thread goes on at normal priority.
    """
    if not 1 <= int(priority) <= 99:
        raise ValueError(f"a SCHED_FIFO priority is 1-99, got {priority!r}")
    if not hasattr(os, "sched_setscheduler") or not hasattr(os, "SCHED_FIFO"):
        log.warning("no SCHED_FIFO on this platform: the control thread runs at normal priority")
        return 0
    try:
        # pid 0 is the calling thread on Linux (the scheduling policy is per thread)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except PermissionError:
        log.warning("SCHED_FIFO %d refused (needs root, CAP_SYS_NICE or `ulimit -r %d`): the control "
                    "thread runs at normal priority and may miss deadlines on a busy machine",
                    priority, priority)
        return 0
    except OSError as exc:
        log.warning("SCHED_FIFO %d failed (%s): the control thread runs at normal priority", priority, exc)
        return 0
    return int(priority)

