"""The one clock of patternbench: seconds are measured here, and decide nothing by default.

Every ``seconds`` field of a result is a difference of :func:`now` readings. No default
budget reads it: budgets count work (links, Newton steps, estimated flops, eigenvalue
problems), so the same command gives the same numbers on an idle and on a busy machine.
A wall-clock limit exists only where the user sets one (the ``[lmi] *_seconds`` keys),
and a result it cut short says so.

:func:`use_clock` replaces the clock for a block, so that a test can run the workbench
under a clock that runs fast and check that its numbers do not move.

>>> with use_clock(lambda: 42.0):
...     now()
42.0
"""

import contextlib
import time

__all__ = ["now", "use_clock", "Deadline"]

_clock = time.perf_counter


def now():
    """Seconds of the current clock (``time.perf_counter`` unless :func:`use_clock` set
    another).

    Returns
    -------
    float
        The reading; only differences of two readings mean anything.
    """
    return _clock()


@contextlib.contextmanager
def use_clock(clock):
    """Use ``clock`` (a callable returning seconds) for :func:`now` within the block.

    Parameters
    ----------
    clock : callable () -> float

    Examples
    --------
    >>> fast = lambda: 10.0 * time.perf_counter()   # a clock that runs ten times fast
    >>> with use_clock(fast):
    ...     t0 = now()
    """
    global _clock
    before, _clock = _clock, clock
    try:
        yield
    finally:
        _clock = before


class Deadline:
    """A wall-clock limit the user asked for: ``seconds`` from its creation, or none.

    ``passed()`` is False for ever where ``seconds`` is None (the default everywhere), so a
    result can depend on the clock only where the user opted in; ``hit`` records whether it
    stopped anything, for the record to say so.
    """

    def __init__(self, seconds=None):
        self.seconds = None if seconds is None else float(seconds)
        self._end = None if seconds is None else now() + self.seconds
        self.hit = False

    def left(self):
        """Seconds left (None without a limit)."""
        return None if self._end is None else self._end - now()

    def passed(self, ahead=0.0):
        """Whether the limit has passed, or would ``ahead`` seconds from now; sets ``hit``."""
        if self._end is None or now() + ahead <= self._end:
            return False
        self.hit = True
        return True
