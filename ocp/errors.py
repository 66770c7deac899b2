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
* :class:`ConnectionFailure` (a :class:`ConnectionError`): a service outside the
  package, such as a Dask scheduler, cannot be reached or refuses the connection.

An error about a named file or option is also a :class:`LocatedError`: its message is
"where: key: what was expected", the one line the CLI prints.

numpy and scipy raise ``ValueError`` where a factorisation fails or an intermediate is
not finite. A block that records such a failure catches ``ValueError`` and calls
:func:`reraise_input_error` first, so that a bad input is never recorded as a failed solve.
"""

__all__ = ["PatternbenchError", "InputError", "InvalidMatrixError", "GraphError",
           "PatternError", "NotStabilizableError", "NotObservableError", "NumericalFailure",
           "ConnectionFailure", "LocatedError", "reraise_input_error"]


class PatternbenchError(Exception):
    """Base class of every error raised by patternbench."""


class InputError(PatternbenchError, ValueError):
    """Base class of the errors that an input (argument or scenario value) causes."""


class LocatedError(PatternbenchError):
    """An error about one key of a named file or option: "where: key: what was expected"."""

    def __init__(self, path, key, expected):
        self.path, self.key, self.expected = str(path), key, expected
        super().__init__(f"{path}: {key}: {expected}")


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


class ConnectionFailure(PatternbenchError, ConnectionError):
    """A service outside the package (a Dask scheduler) cannot be reached or refused us."""


def reraise_input_error(exc):
    """Raise ``exc`` again when it is an :class:`InputError`; otherwise return.

    Called first in an ``except ValueError`` block that records a library's failure, since
    :class:`InputError` is a ``ValueError`` too.
    """
    if isinstance(exc, InputError):
        raise exc
