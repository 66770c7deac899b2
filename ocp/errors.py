"""Exceptions raised by patternbench.

Input errors subclass :class:`ValueError` (python-control style) so callers
can catch them generically; numerical failures are *not* exceptions by
default: solvers return result objects with a ``status`` instead.
"""

__all__ = ["PatternbenchError", "InvalidMatrixError", "GraphError",
           "PatternError", "NotStabilizableError", "NumericalFailure"]


class PatternbenchError(ValueError):
    """Base class of every input error raised by patternbench."""


class InvalidMatrixError(PatternbenchError):
    """A matrix argument has the wrong shape, is not finite or not symmetric."""


class GraphError(PatternbenchError):
    """A graph cannot be built from the given description."""


class PatternError(PatternbenchError):
    """A pattern vector alpha is not a valid +-1 vector for the graph."""


class NotStabilizableError(PatternbenchError):
    """(A, B) is not stabilizable, so no PSD Riccati solution is a value function."""


class NumericalFailure(RuntimeError):
    """A numerical method did not reach its stated accuracy.

    Raised only where a caller asked for an exception (``check=True``);
    otherwise the failure is carried in a result's ``status``.
    """
