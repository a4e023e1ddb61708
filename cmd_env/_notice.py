"""The compile notice: a line on stderr while a first call of this process compiles numba kernels.

Used by the env core (its first reset and step per task) and by the MuJoCo models (their first
reset, period and physics steps, :mod:`cmd_env.mujoco.sim`): after an install or an edit of
``cmd_env`` those compile for seconds to a minute, and a silent minute looks like a hang.
``CMD_BENCH_COMPILE_NOTICE_AFTER`` (seconds, default 2) sets how long a first call runs before
its notice is shown.
"""

from __future__ import annotations

import os
import sys

_AFTER = float(os.environ.get("CMD_BENCH_COMPILE_NOTICE_AFTER", "2.0"))


class CompileNotice:
    """A line on stderr when a compiled call of this process takes more than ``after`` s
    (numba compiling ``kernels`` on first use: ~50 s after an install or an edit), and one when
    it is done. ``what`` joins :attr:`seen` when the call starts, so a caller that checks
    :attr:`seen` first pays one set lookup afterwards, and a call made again from inside the
    first one (the MuJoCo models re-enter their own method) runs without a second notice."""

    seen: set = set()

    def __init__(self, what: str, after: float | None = None, kernels: str = "the environment kernels"):
        self.what, self.after, self.kernels = what, _AFTER if after is None else after, kernels

    def __enter__(self):
        import threading
        import time

        CompileNotice.seen.add(self.what)
        self.t0 = time.perf_counter()
        self.shown = False

        def show():
            self.shown = True
            print(f"cmd_env: compiling {self.kernels} ({self.what}; first use after an install or an "
                  "edit, up to ~1 min; cached afterwards) ...", file=sys.stderr, flush=True)

        self.timer = threading.Timer(self.after, show)
        self.timer.daemon = True
        self.timer.start()
        return self

    def __exit__(self, *exc):
        import time

        self.timer.cancel()
        if self.shown:
            print(f"cmd_env: compiled in {time.perf_counter() - self.t0:.0f} s", file=sys.stderr, flush=True)
        return False
