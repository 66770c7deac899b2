"""What every rung of the ladder is a function of: one :class:`LadderContext`.

The context holds the problem, the paper's design and its threshold, the ``[lmi]``
settings, and three things that stay in the calling process: the progress callback, the
executor and the re-run of the distributed loop. A context shipped to another process
(pickled) carries only the data.
"""

from dataclasses import dataclass

import numpy as np

from ocp.errors import NumericalFailure
from ocp.observer import stability_threshold

from ..interior.solvers import CODESIGN_SOLVERS, SCALAR_LMI_SOLVERS, resolve_solver
from .settings import LadderSettings

__all__ = ["LadderContext", "OwnThreshold", "FAILURES", "paper_T_multiple", "own_threshold"]

#: What a rung's solve may raise that is recorded as its failure.
FAILURES = (NumericalFailure, np.linalg.LinAlgError, ArithmeticError, MemoryError)


def _quiet(_msg):
    return None


@dataclass(frozen=True)
class LadderContext:
    """The inputs of every rung.

    Attributes
    ----------
    problem : ocp.PatternProblem
    design : ocp.observer.ObserverDesign
        The paper's observer (Section 5).
    settings : LadderSettings
        The scenario's ``[lmi]`` table.
    threshold : ocp.observer.ThresholdResult
        The paper's design's exact threshold.
    progress : callable (str) -> None
    executor : object with ``submit(fn)`` returning a future, or None
        Where the rungs that need nothing of the others run meanwhile (None: here).
    rerun : callable (chi, T_list) -> dict, or None
        Re-runs the distributed loop with a certified chi.
    """

    problem: object
    design: object
    settings: LadderSettings
    threshold: object
    progress: object = _quiet
    executor: object = None
    rerun: object = None

    def __reduce__(self):
        # shipped elsewhere: the data only (the callbacks and the executor stay here)
        return (LadderContext, (self.problem, self.design, self.settings, self.threshold))

    @property
    def size(self):
        """m(n+m), the order of W^(chi)."""
        return self.problem.m * self.problem.N

    @property
    def codesign_solver(self):
        """The co-designs' solver, resolved by structure where the settings say "auto"."""
        return resolve_solver(self.settings.codesign_solver, CODESIGN_SOLVERS)

    @property
    def lmi_solver(self):
        """The one-variable LMIs' solver, resolved by structure where the settings say
        "auto"."""
        return resolve_solver(self.settings.lmi_solver, SCALAR_LMI_SOLVERS)


@dataclass(frozen=True)
class OwnThreshold:
    """A design's own exact threshold, where its chain starts, and how it was found."""

    threshold: float
    found_by: str
    rounding_band_relative: float = None


def paper_T_multiple(design, T_list):
    """alpha when every T_j equals alpha T (the paper's T) to 1e-14 of its norm, else None.

    Then blkdiag(T_j^{-1}) = blkdiag(T^{-1}) / alpha, so W^(chi) for T_list is the paper's
    W^(chi / alpha) and its threshold is alpha times the paper's (a co-design stopped at its
    feasible start, the paper's T scaled to T >= I, is such a design)."""
    T = design.T
    alpha = float(np.sum(T_list[0] * T) / np.sum(T * T))
    if not alpha > 0:
        return None
    for Tj in T_list:
        if np.linalg.norm(Tj - alpha * T) > 1e-14 * np.linalg.norm(Tj):
            return None
    return alpha


def own_threshold(ctx, chi, T_list):
    """The :class:`OwnThreshold` of the design with these T_j, certified at ``chi``, or None
    where it is not found."""
    paper = ctx.threshold
    alpha = paper_T_multiple(ctx.design, T_list)
    if alpha is not None and paper.threshold is not None:
        # W(chi) is the paper's W(chi / alpha): the same relative rounding band
        return OwnThreshold(alpha * paper.threshold,
                            f"T_j = {alpha:.6g} x the paper's T, so W(chi) is the paper's "
                            f"W(chi / {alpha:.6g}): {alpha:.6g} x the paper's threshold",
                            paper.rounding_band_relative)
    # the certified chi proves W^(chi) Hurwitz for these T_j: the scan's ceiling, from which
    # it walks down to the crossing its chain starts from
    th = stability_threshold(ctx.problem, ctx.design, T_list, ceiling=chi, scan="down")
    if th.threshold is None:
        return None
    return OwnThreshold(th.threshold, "spectral bisection", th.rounding_band_relative)
