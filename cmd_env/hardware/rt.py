"""Real-time scheduling for the fixed-rate loops (Linux ``SCHED_FIFO``), where permitted.

``with realtime(priority) as status:`` runs the block with the calling thread under
``SCHED_FIFO`` at ``priority`` (1-99) and restores the previous policy afterwards. Without the
permission (not root / no ``CAP_SYS_NICE``) or off Linux the block runs under the normal
scheduler and ``status`` says why. ``priority=None`` leaves the scheduler alone. The loops
always sleep part of every period, and Linux caps real-time threads at 95 % of a CPU
(``sched_rt_runtime_us``), so a real-time loop cannot lock up a core.
"""

from __future__ import annotations

import contextlib
import os


@contextlib.contextmanager
def realtime(priority: int | None):
    if priority is None:
        yield "normal scheduler (real-time priority not requested)"
        return
    if not hasattr(os, "sched_setscheduler"):
        yield "normal scheduler (SCHED_FIFO not available on this OS)"
        return
    old_policy = os.sched_getscheduler(0)
    old_param = os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (OSError, ValueError) as e:
        yield f"normal scheduler (SCHED_FIFO {priority} refused: {e})"
        return
    try:
        yield f"SCHED_FIFO priority {int(priority)}"
    finally:
        os.sched_setscheduler(0, old_policy, old_param)


@contextlib.contextmanager
def pinned(cpus):
    """Run the block with the calling thread on the CPUs ``cpus`` (an int or a set of ints;
    ``os.sched_setaffinity``) and restore the previous set afterwards; ``None`` leaves the
    affinity alone. Yields a status string like :func:`realtime`. Pinning the adapter and the
    simulated robot to different CPUs keeps two real-time loops from competing for one core."""
    if cpus is None:
        yield "any CPU"
        return
    want = {int(cpus)} if isinstance(cpus, (int, str)) else {int(c) for c in cpus}
    if not hasattr(os, "sched_setaffinity"):
        yield "any CPU (CPU affinity not available on this OS)"
        return
    old = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, want)
    except (OSError, ValueError) as e:
        yield f"any CPU (affinity {sorted(want)} refused: {e})"
        return
    try:
        yield f"CPU {','.join(map(str, sorted(want)))}"
    finally:
        os.sched_setaffinity(0, old)


def wait_until(deadline: float, spin: float) -> float:
    """Sleep until ``spin`` seconds before ``deadline`` (``time.perf_counter`` clock), busy-wait
    the rest; returns the time it woke (the adapter loop's and the benchmark's timer)."""
    import time

    now = time.perf_counter()
    if deadline - now > spin:
        time.sleep(deadline - now - spin)
    while time.perf_counter() < deadline:
        pass
    return time.perf_counter()
