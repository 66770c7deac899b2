"""The one error hierarchy of patternbench: input errors and numerical failures.

Every exception the package raises derives from :class:`PatternbenchError`.
Two branches hang below it:

* :class:`InputError` (a :class:`ValueError`, python-control style): the
  caller gave something the theory or the code cannot take. The CLI maps it
  to exit code 2 and one line on stderr.
* :class:`NumericalFailure` (a :class:`RuntimeError`): a method did not reach
  its stated accuracy or its iteration cap. Solvers prefer to return a result
  with a ``status``; where one is raised, the analysis section that called it
  records the reason in results.json instead of a number.
"""

__all__ = ["PatternbenchError", "InputError", "InvalidMatrixError", "GraphError",
           "PatternError", "NotStabilizableError", "NotObservableError", "NumericalFailure"]


class PatternbenchError(Exception):
    """Base class of every error raised by patternbench."""


class InputError(PatternbenchError, ValueError):
    """Base class of the errors that an input (argument or scenario value) causes."""


class InvalidMatrixError(InputError):
    """A matrix argument has the wrong shape, is not finite or not symmetric."""


class GraphError(InputError):
    """A graph cannot be built from the given description."""


class PatternError(InputError):
    """A pattern vector alpha is not a valid +-1 vector for the graph."""


class NotStabilizableError(InputError):
    """(A, B) is not stabilizable, so no PSD Riccati solution is a value function."""


class NotObservableError(InputError):
    """(Abar, C) is not observable from the leaders, so no distributed observer exists."""


class NumericalFailure(PatternbenchError, RuntimeError):
    """A numerical method did not reach its stated accuracy or hit its iteration cap.

    Raised only where a caller asked for an exception (``check=True``) or where a
    method cannot continue; otherwise the failure is carried in a result's ``status``.
    """
