"""Project exceptions. Each subclasses a builtin so callers can catch the builtin.

Messages name the offending field and the allowed range, and say what to do.
"""

from __future__ import annotations


class CMDError(Exception):
    """Base class of every cmd-bench error."""


class ParameterError(CMDError, ValueError):
    """An invalid physical parameter (names the field and the allowed range)."""

    def __init__(self, field: str, value, allowed: str, hint: str = ""):
        self.field = field
        self.value = value
        self.allowed = allowed
        msg = f"invalid parameter {field}={value!r}: allowed {allowed}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)


class StateShapeError(CMDError, ValueError):
    """An array argument with the wrong trailing shape or non-finite entries."""


class InfeasibleError(CMDError, ValueError):
    """A requested input or reference cannot be realised under the stated limits."""


class ConvergenceError(CMDError, RuntimeError):
    """An iterative solve (Newton-Raphson, QP) did not converge."""


class MissingDependencyError(CMDError, ImportError):
    """An optional dependency is missing; the message gives the pip command."""

    def __init__(self, package: str, extra: str | None = None, purpose: str = ""):
        cmd = f"pip install 'cmd-bench[{extra}]'" if extra else f"pip install {package}"
        msg = f"{package} is required{(' for ' + purpose) if purpose else ''}: {cmd}"
        super().__init__(msg)
