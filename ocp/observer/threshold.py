"""The exact stability threshold of W^(chi): the smallest chi with W^(chi) Hurwitz (eq. 26).

An upward log-scan in chi, then a bracketed secant (Illinois regula falsi with a bisection
safeguard) on the spectral abscissa, each sign trusted only above its rounding level. With
two or more leaders a chi is read off the slow-fast split of W^(chi) wherever the split
converges and decides the sign, at the cost of an N x N eigenvalue problem and one LU
instead of the eigenvalue problem of order mN (:class:`_AbscissaOracle`), and the crossing
is then located again on the slow subsystem of W^(chi)
(:mod:`ocp.observer.slow_fast`): the same eigenvalue crossing, read off an N x N matrix
whose rounding level is that of W(0) rather than of chi ||M||, so that the threshold is
resolved where the spectral abscissa of W^(chi) itself leaves its sign undecided. Where that
sign is undecided in the scan, the scan reads the split there instead. From order
:data:`KRYLOV_MIN_DIM` on, an unstable chi is read first off a few Ritz values of the Cayley
transform of W^(chi) (:func:`ocp.linalg.cayley_eigenpairs`), one LU instead of a dense
eigenvalue problem.
"""

import enum
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..errors import InputError, NumericalFailure
from ..linalg import cayley_eigenpairs, eigenvalue_condition, eigenvalue_level, norm_2
from ..rounding import EPS, eigenvalue_rounding_level, rounding_level
from .design import paper_chi_bound
from .error_dynamics import coupling_direction, observer_drift
from .slow_fast import SlowFastSystem
from .structure import ErrorMatrixStructure

__all__ = ["ThresholdStatus", "ThresholdResult", "stability_threshold", "threshold_survey",
           "with_survey"]


class ThresholdStatus(str, enum.Enum):
    """How the threshold search ended (stored in results.json by its value)."""

    #: the threshold was found
    OK = "ok"
    #: rounding stopped the scan before W^(chi) was stable; ``bracket`` holds the threshold
    UNDECIDED = "undecided"
    #: W^(chi) is decided not stable at the proven ceiling itself
    FAILED = "failed"


@dataclass(frozen=True)
class ThresholdResult:
    """The exact stability threshold of W^(chi) and how it was found (eq. 26).

    Attributes
    ----------
    status : ThresholdStatus
    threshold : float or None
        The smallest chi with W^(chi) Hurwitz (None unless ``status`` is OK).
    intervals : list of [lo, hi]
        The chi intervals read stable.
    monotone : bool or None
        One stable interval on the scanned range (None: not looked at below the crossing).
    reason : str or None
        Why there is no threshold (for people).
    bracket : list or None
        [last chi decided not stable, ceiling] where the scan was undecided.
    ceiling, ceiling_from :
        The proven ceiling of the scan and what proves it.
    scan : str
        "up" or "down".
    scanned_to, scanned_from : float or None
        The last and the first chi a scan read.
    evaluations, eigenvalue_problems : int
        The chi read, and the eigenvalue problems of W^(chi) itself among them.
    marginal_at_zero : bool or None
    rounding_band_relative : float or None
        Half-width, relative to the threshold, of the band where the sign of the spectral
        abscissa is below its rounding level.
    abscissa_at_threshold, abscissa_rounding_level_at_threshold : float or None
    bisected_threshold : float or None
        The crossing bisected on W^(chi) itself.
    threshold_located_by : str or None
        What located the threshold (the bisection, or the slow subsystem).
    slow_subsystem : dict or None
        The slow subsystem's crossing, or why there is none.
    survey : dict or None
        :func:`threshold_survey`'s readings below a downward scan (:func:`with_survey`).
    """

    status: ThresholdStatus
    threshold: float = None
    intervals: list = field(default_factory=list)
    monotone: bool = None
    reason: str = None
    bracket: list = None
    ceiling: float = None
    ceiling_from: str = None
    scan: str = None
    scanned_to: float = None
    scanned_from: float = None
    evaluations: int = 0
    eigenvalue_problems: int = 0
    marginal_at_zero: bool = None
    rounding_band_relative: float = None
    abscissa_at_threshold: float = None
    abscissa_rounding_level_at_threshold: float = None
    bisected_threshold: float = None
    threshold_located_by: str = None
    slow_subsystem: dict = None
    survey: dict = None

    @classmethod
    def of(cls, record):
        """From the search's record (unknown keys are a bug: they raise TypeError)."""
        return cls(**{**record, "status": ThresholdStatus(record["status"])})

    def as_dict(self):
        """Every field, by name (``status`` by its value)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["status"] = self.status.value
        return out


def stability_threshold(problem, design, T_list=None, chi_min=1e-3, ceiling=None,
                        per_decade=1, decades_after=3, tol=1e-6, scan="up"):
    """Smallest chi with W^(chi) Hurwitz (eq. 26): an upward log-scan, then bisection.

    The scan climbs from ``chi_min`` in ``per_decade`` steps per decade until W^(chi) is
    Hurwitz, then goes on for ``decades_after`` decades to detect non-monotone stability,
    and never past ``ceiling``: a chi above which W^(chi) is proven Hurwitz, so that the
    threshold is at most the ceiling. For the paper's T (``T_list`` None) the ceiling is the
    bound (16) (Theorem 2, :func:`ocp.observer.paper_chi_bound`); for other T_j it must be
    given, e.g. the chi that an LMI certified for them. Each stable interval's lower end
    is bisected to relative accuracy ``tol``. The threshold is the lower end of the last
    interval (stable up to the end of the scan). The spectral abscissa is only trusted
    where it exceeds its rounding level (:func:`ocp.linalg.eigenvalue_rounding_level`, or
    the sharper :func:`ocp.linalg.eigenvalue_level` of the rightmost eigenvalue where that
    one does not decide); the scan stops at the first chi where it does not, except at
    chi = 0, where a marginal W(0) counts as not stable (``marginal_at_zero``) and the
    threshold is bisected in (0, first stable chi] to an absolute floor ``tol * chi_min``.
    With a single leader (lambda_2(L_1) = 0) W does not depend on chi: the threshold is 0
    if W^(0) is Hurwitz.

    ``scan="down"`` walks the same grid from the ceiling downward to the first chi decided
    not stable: it locates only the stable interval that holds the ceiling, the lower end
    from which a chain of certificates can start, in the few evaluations between the
    ceiling and the crossing instead of every decade from ``chi_min`` up. It does not look
    below the crossing, so ``monotone`` is None. Undecided chi above every decided one are
    passed over (the ceiling's proof covers them); one below a stable chi stops it with
    status "undecided" and the bracket [0, lowest stable chi seen].

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
        From :func:`ocp.observer.design_observer`.
    T_list : list of ndarray, optional
        The leaders' T_j (default: the paper's T for every leader).
    chi_min : float
        Where the upward scan starts.
    ceiling : float, optional
        A chi above which W^(chi) is proven Hurwitz (required with ``T_list``).
    per_decade : int
        Scan points per decade.
    decades_after : int
        Decades scanned past the first stable chi.
    tol : float
        Relative accuracy of each bisection.
    scan : {"up", "down"}
        The scan's direction.

    Returns
    -------
    ThresholdResult
        ``status`` OK; UNDECIDED where rounding stopped the scan before W^(chi) was stable,
        with the ``bracket`` [last chi decided not stable, ceiling] that holds the
        threshold; FAILED where W^(chi) is decided not stable at the ceiling itself, which
        the ceiling's proof excludes. ``eigenvalue_problems`` counts those of W^(chi) itself
        among the chi read (the others were read off the slow-fast split).

    Raises
    ------
    InputError
        ``T_list`` given without a ``ceiling``; ``scan`` neither "up" nor "down".
    """
    if scan not in ("up", "down"):
        raise InputError(f"stability_threshold: scan must be 'up' or 'down', not {scan!r}")
    ceiling, ceiling_from = _proven_ceiling(design, T_list, ceiling)
    sa = _AbscissaOracle(problem, design, T_list, eager=scan == "down")
    grid = _scan_grid(chi_min, ceiling, per_decade)
    if scan == "up":
        status, scanned, first_stable, marginal0, stop = _log_scan(sa, grid, chi_min,
                                                                   decades_after)
    else:
        status, scanned, first_stable, marginal0, stop = _down_scan(sa, grid[::-1])
    out = {"ceiling": ceiling, "ceiling_from": ceiling_from, "scan": scan,
           "scanned_to": float(scanned[-1]) if scanned else None}
    if first_stable is None:
        out.update(_no_stable_chi(scanned, stop, ceiling, ceiling_from), threshold=None,
                   intervals=[], monotone=None)
    elif scan == "down" and stop is not None:
        out.update(_undecided_below(scanned, stop, ceiling_from))
    else:
        if scan == "down":   # where the readings below start (threshold_survey)
            out["scanned_from"] = float(scanned[0])
        out.update(_threshold_of_scan(sa, status, scanned, tol, chi_min),
                   marginal_at_zero=marginal0)
        if scan == "down":
            out["monotone"] = None   # nothing below the crossing was looked at
        if out.get("threshold"):
            out.update(_slow_subsystem_crossing(out, sa))
            slow = out.get("slow_subsystem") or {}
            out.update(_rounding_band(sa, out["threshold"], slow.get("slope")
                                      if "reason" not in slow else None))
    out.update(evaluations=sa.evaluations, eigenvalue_problems=sa.full_evaluations)
    return ThresholdResult.of(out)


def threshold_survey(problem, design, threshold, T_list=None, chi_min=1e-3, per_decade=1,
                     tol=1e-6):
    """The upward scan's readings below a downward scan's crossing (eq. 26).

    A downward scan (``scan="down"`` of :func:`stability_threshold`) locates the threshold
    without looking below it; this reads W^(chi) at every point of the upward scan's grid
    (the same ``chi_min`` and ``per_decade``) below the lowest chi that scan read, from the
    bottom up, and bisects the lower end of each stable run it meets as the upward scan
    does. :func:`with_survey` puts the two together. The readings are independent of the
    threshold's, so they can run elsewhere while the threshold is used.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
    threshold : ThresholdResult
        A downward scan's result.
    T_list : list of ndarray, optional
        The leaders' T_j, as given to that scan.
    chi_min, per_decade, tol : float, int, float
        The upward scan's grid and bisection accuracy (:func:`stability_threshold`).

    Returns
    -------
    dict
        With ``monotone`` (True: no chi read below is stable; False: some are, their
    ``intervals_below``; None where a reading's sign is within its rounding level, at
    ``undecided_at``, or where there was no downward scan to survey below, with ``reason``),
    ``intervals_below``, ``evaluations`` and ``eigenvalue_problems``.
    """
    lowest = threshold.scanned_from
    if threshold.status != ThresholdStatus.OK or lowest is None:
        return {"monotone": None, "intervals_below": [], "evaluations": 0,
                "eigenvalue_problems": 0, "reason": "no downward scan's crossing to survey below"}
    sa = _AbscissaOracle(problem, design, T_list)
    status, scanned, stop = [], [], None
    for c in _scan_grid(chi_min, threshold.ceiling, per_decade):
        if c >= lowest:
            break
        a_, noise = sa(c)
        if abs(a_) <= noise and c != 0.0:
            stop = c
            break
        # a marginal W(0) counts as not stable, as in the upward scan
        status.append(abs(a_) > noise and a_ < 0)
        scanned.append(c)
    intervals = _refined_intervals(sa, _stable_runs(status), scanned, tol, chi_min)
    monotone = False if intervals else (None if stop is not None else True)
    out = {"monotone": monotone, "intervals_below": intervals, "evaluations": sa.evaluations,
           "eigenvalue_problems": sa.full_evaluations}
    if stop is not None:
        out["undecided_at"] = float(stop)
    return out


def with_survey(threshold, survey):
    """A downward scan's threshold record with :func:`threshold_survey`'s readings below it:
    the stable intervals below first, and ``monotone`` as the upward scan would give it."""
    return replace(threshold, intervals=survey["intervals_below"] + threshold.intervals,
                   monotone=survey["monotone"], survey=survey)


#: The relative distance from the secant estimate at which the slow subsystem's crossing is
#: first bracketed, doubled until its abscissa changes sign, up to the last value.
SLOW_BRACKET = (1e-6, 0.25)
#: Relative width to which the slow subsystem's crossing is located (or its rounding band).
SLOW_TOL = 1e-12


class _SlowOracle:
    """chi -> (abscissa of the slow subsystem A_s, its level) with the interface of
    :class:`_AbscissaOracle`; the level is kappa(lam) (10 eps ||A_s||_2 + the estimate of
    A_s's error from the fixed point's residual). A split that does not converge raises
    NumericalFailure (no crossing is read from it)."""

    def __init__(self, system):
        self.system = system
        self.evaluations = 0
        self._seen = {}

    def _read(self, c):
        if c not in self._seen:
            self.evaluations += 1
            sp = self.system.split(c, to_floor=True)
            if not sp.converged:
                raise NumericalFailure(
                    f"the fast manifold's fixed point did not converge at chi = {c:.8g} "
                    f"(relative residual {sp.residual:.1e} after {sp.steps} steps)")
            self._seen[c] = (sp, _rightmost(sp.slow))
        return self._seen[c]

    def abscissa(self, c):
        return float(self._read(c)[1].real)

    def __call__(self, c):
        sp, lam = self._read(c)
        return float(lam.real), _slow_level(sp, lam)


def _rightmost(A):
    """The eigenvalue of A with the largest real part."""
    w = np.linalg.eigvals(A)
    return w[int(np.argmax(w.real))]


def _slow_level(sp, lam):
    """The level of the eigenvalue lam of A_s: its rounding level plus kappa(lam) times the
    estimate of A_s's error from the fixed point's residual."""
    return eigenvalue_level(sp.slow, lam) + eigenvalue_condition(sp.slow, lam) * sp.slow_error


def _slow_subsystem_crossing(scan, sa):
    """The threshold located on the slow subsystem, or the bisected one kept with the reason.

    The crossing is bracketed around the secant estimate from the bisected threshold
    (:func:`_slow_bracket`) and located by the same regula falsi (:func:`_bisect_crossing`).
    It is kept only where the spectral abscissa of W^(chi) there is not decided positive (the
    two readings of one eigenvalue must agree); ``slow_subsystem`` records it either way."""
    thr = scan["threshold"]
    rec = {"bisected_threshold": thr, "threshold_located_by": "bisection on W^(chi)"}
    if sa.system is None:
        return rec
    try:
        so = _SlowOracle(sa.system)
        lo, hi = _slow_bracket(so, thr)
        if lo is None:
            rec["slow_subsystem"] = {"reason": hi}
            return rec
        x = _bisect_crossing(so, lo, hi, SLOW_TOL, thr)
        a_full, level = sa.full(x)
    except (NumericalFailure, np.linalg.LinAlgError) as exc:
        rec["slow_subsystem"] = {"reason": f"no slow-fast split: {exc}"}
        return rec
    a_slow, slow_level = so(x)
    slope = (so.abscissa(x * (1 + 1e-4)) - a_slow) / (1e-4 * x)
    info = {"threshold": float(x), "abscissa": a_slow, "level": slow_level, "slope": float(slope),
            "rounding_band_relative": float(slow_level / -slope / x) if slope < 0 else None,
            "evaluations": so.evaluations, "full_abscissa": a_full, "full_level": level}
    if a_full > level:
        info["reason"] = (f"W^(chi) is decided unstable at the slow subsystem's crossing "
                          f"{x:.10g} (abscissa {a_full:.2e} > level {level:.1e}): not used")
        rec["slow_subsystem"] = info
        return rec
    rec.update(threshold=float(x), slow_subsystem=info,
               threshold_located_by="regula falsi on the slow subsystem")
    return rec


def _slow_bracket(so, thr):
    """(lo, hi) around the slow subsystem's crossing near ``thr`` (lo unstable, hi stable),
    or (None, why): from the secant estimate through thr and thr (1 + 1e-3), outward by
    relative steps doubling from 1e-6 up to 0.25."""
    a0 = so.abscissa(thr)
    slope = (so.abscissa(thr * (1 + 1e-3)) - a0) / (1e-3 * thr)
    x = thr - a0 / slope if slope < 0 else thr
    if not 0.5 * thr < x < 2 * thr:
        x = thr
    d, top = SLOW_BRACKET
    stable = so.abscissa(x) < 0
    while d <= top:
        c = x * (1 - d) if stable else x * (1 + d)
        if (so.abscissa(c) < 0) != stable:
            return (c, x) if stable else (x, c)
        d *= 2
    return None, (f"the slow subsystem's abscissa does not change sign within "
                  f"{top:g} of the bisected threshold")


def _threshold_of_scan(sa, status, scanned, tol, chi_min):
    """The stable intervals of a scan that met a stable chi, each lower end bisected; the
    threshold is the last one's, if it reaches the end of the scan."""
    intervals = _stable_runs(status)
    refined = _refined_intervals(sa, intervals, scanned, tol, chi_min)
    last_ok = intervals[-1][1] == len(status) - 1
    thr = refined[-1][0] if last_ok else None
    out = {"status": "ok" if last_ok else "failed", "threshold": thr, "intervals": refined,
           "monotone": len(refined) == 1 and last_ok}
    if thr is None:
        out["reason"] = "W^(chi) loses stability again before the end of the scan"
    return out


def _proven_ceiling(design, T_list, ceiling):
    """(ceiling, where it comes from): the given one, the bound (16) for the paper's T, or 0
    where W does not depend on chi."""
    if design.lambda2 <= 0:
        return 0.0, "a single leader: W does not depend on chi"
    if ceiling is not None:
        return float(ceiling), "given"
    if T_list is not None:
        raise InputError("stability_threshold needs a ceiling for T_j other than the paper's "
                         "T: pass ceiling=, a chi proven to make W^(chi) Hurwitz (e.g. the "
                         "chi an LMI certified for these T_j)")
    return paper_chi_bound(design), "bound (16)"


def _scan_grid(chi_min, ceiling, per_decade):
    """0, then ``per_decade`` points per decade from ``chi_min`` below the ceiling, then
    the ceiling itself."""
    if ceiling <= 0:
        return [0.0]
    if ceiling <= chi_min:
        return [0.0, ceiling]
    k = int(np.ceil(np.log10(ceiling / chi_min) * per_decade))
    pts = [c for c in 10.0 ** (np.log10(chi_min) + np.arange(k + 1) / per_decade) if c < ceiling]
    return [0.0] + pts + [ceiling]


def _no_stable_chi(scanned, stop, ceiling, ceiling_from):
    """Status and reason of a scan that met no stable chi."""
    if ceiling <= 0:
        return {"status": "failed" if stop is None else "undecided", "reason": (
            "W does not depend on chi (a single leader) and "
            + ("is not Hurwitz" if stop is None else
               "its spectral abscissa is within its rounding level"))}
    if stop is not None:
        lo = scanned[-1] if scanned else 0.0
        return {"status": "undecided", "bracket": [float(lo), ceiling], "reason": (
            f"the spectral abscissa of W^(chi) is within its rounding level at chi = "
            f"{stop:.3g}, so its sign is not decided there; the threshold lies in "
            f"[{lo:.6g}, {ceiling:.6g}] ({ceiling_from} proves W^(chi) Hurwitz above "
            f"{ceiling:.6g})")}
    return {"status": "failed", "reason": (
        f"W^(chi) is decided not Hurwitz at chi = {ceiling:.6g}, where {ceiling_from} proves "
        "it Hurwitz: the design or its data do not meet that proof's assumptions")}


def _rounding_band(sa, thr, slope=None):
    """The abscissa of W^(chi) itself and its rounding level at the threshold, and the chi
    band around it where its sign is not decided in double, relative: the level over the
    abscissa's slope, ``slope`` where given (the slow subsystem's, whose eigenvalue is the
    one that crosses), else W^(chi)'s own up to 1.01 x."""
    a_thr, level = sa.full(thr)
    out = {"abscissa_at_threshold": a_thr, "abscissa_rounding_level_at_threshold": level,
           "rounding_band_relative": None}
    if thr > 0:   # (a threshold of 0 is W(0) Hurwitz: no crossing to resolve)
        if slope is None:
            slope = (sa.full_abscissa(1.01 * thr) - a_thr) / (0.01 * thr)
        if slope < 0:
            out["rounding_band_relative"] = float(level / -slope / thr)
    return out


#: Fixed-point steps a split gets where it stands in for the eigenvalue problem of W^(chi):
#: one that contracts more slowly costs about as much as the eigenvalue problem it saves.
READING_SPLIT_STEPS = 30
#: Order m N from which an unstable W^(chi) is first read off a few Ritz values of its
#: Cayley transform (:func:`ocp.linalg.cayley_eigenpairs`): one LU instead of the dense
#: eigenvalue problem, which costs about ten of them.
KRYLOV_MIN_DIM = 2048


class _AbscissaOracle:
    """chi -> (spectral abscissa of W^(chi), its rounding level); counts its evaluations.

    W^(chi) = W^(0) - chi M with W^(0) and M formed once; each chi is read once (the
    bisection revisits the scan's ends). With two or more leaders a chi is first read off
    the slow-fast split (:meth:`_split_reading`): an N x N eigenvalue problem and one LU of
    the fast block instead of the eigenvalue problem of order mN, where the split converges
    within :data:`READING_SPLIT_STEPS` steps: the sign of the slow subsystem's rightmost
    eigenvalue, where it is beyond its level, and for a stable reading only where the fast
    block's logarithmic norm is below minus its level. It is tried at a chi only above every
    chi where a split did not converge, and, unless ``eager``, only from a tenth of the
    lowest chi read stable: the split converges where the fast modes are fast, which they
    are not far below the crossing. Elsewhere, and at every chi :meth:`full` is asked for,
    the eigenvalues of W^(chi) itself are computed, with the norm-wise rounding level, and
    the sharper level of the rightmost eigenvalue, which costs an inverse iteration, only
    when asked for and only where the norm-wise one does not decide (:meth:`abscissa` does
    not ask). A split reading's abscissa is the slow subsystem's, the eigenvalue that
    crosses; its level is an estimate (:class:`_SlowOracle`), as the double-precision
    reading of W^(chi) is: proofs about W^(chi) are :mod:`lmi.chains.bracket`'s. From order
    :data:`KRYLOV_MIN_DIM` on, a chi below every stable one is first read off the Cayley
    transform's Ritz values (:meth:`_krylov_reading`, which decides instability only), up
    to the first chi where ARPACK does not converge; the split is tried wherever they leave
    the sign open.
    """

    def __init__(self, problem, design, T_list, eager=False):
        self.W0 = observer_drift(problem, design) + design.K_coupling
        self.M = coupling_direction(problem, design, T_list)
        # whether unstable chi are read off the Cayley transform first, up to where it fails;
        # from the same order on, where the design has one T, its solves and the splits run
        # through W^(chi)'s structure
        self._krylov, self._krylov_failed = self.M.shape[0] >= KRYLOV_MIN_DIM, np.inf
        splits = problem.m >= 2 and design.lambda2 > 0
        self._structure = (ErrorMatrixStructure(problem, design)
                           if self._krylov and T_list is None and splits else None)
        self.system = (SlowFastSystem(problem, design, T_list, self._structure)
                       if splits else None)
        self.evaluations = self.full_evaluations = 0
        self._eager, self._split_failed, self._lowest_stable = eager, 0.0, np.inf
        self._seen, self._full = {}, {}

    def _full_eig(self, c):
        if c not in self._full:
            self.full_evaluations += 1
            W = self.W0 - c * self.M
            # rightmost eigenvalue, its norm-wise level, whether that level is final
            self._full[c] = [_rightmost(W), eigenvalue_rounding_level(W), False]
        return self._full[c]

    def _split_worth(self, c):
        # from KRYLOV_MIN_DIM on, wherever the Ritz values left it: the split's LU costs a
        # tenth of the eigenvalue problem it may save
        return (self.system is not None and c > self._split_failed
                and (self._eager or c >= 0.1 * self._lowest_stable or self._krylov))

    def _split_reading(self, c):
        """[rightmost eigenvalue of A_s, its level, True] from the split at c; None where the
        split does not converge, or where A_s is stable but the fast block is not shown to be
        (:func:`_fast_block_stable`)."""
        sp = self.system.split(c, max_steps=READING_SPLIT_STEPS, to_floor=True)
        if not sp.converged:
            self._split_failed = max(self._split_failed, c)
            return None
        lam = _rightmost(sp.slow)
        level = _slow_level(sp, lam)
        # within its level the slow reading leaves the sign undecided, and W^(chi)'s own
        # reading, whose level is larger, would too
        if lam.real >= -level or _fast_block_stable(sp):
            return [lam, level, True]
        return None

    def _krylov_reading(self, c):
        """[Ritz value lam, its level, True] of W^(chi) decided unstable: Re lam beyond its
        level, the norm-wise one plus the Ritz residual, else kappa(lam) times (10 eps
        ||W||_2 + the residual); None where no Ritz value is. An eigenvalue of W^(chi) in
        the right half-plane, not necessarily its rightmost one."""
        W = self.W0 - c * self.M
        pairs = cayley_eigenpairs(W, solver=self._shifted(c))
        if pairs is None:
            # the transform's LU loses accuracy as chi ||M|| grows: no use further up
            self._krylov_failed = min(self._krylov_failed, c)
            return None
        lam, res = pairs.values, pairs.residuals
        i = int(np.argmax(lam.real - res))
        if not lam[i].real - res[i] > 0:
            return None
        level = eigenvalue_rounding_level(W) + res[i]
        if lam[i].real <= level:
            level = pairs.conditions()[i] * (10 * EPS * norm_2(W) + res[i])
        return [lam[i], level, True] if lam[i].real > level else None

    def _shifted(self, c):
        """The structured solver of W^(chi) - I at c, or None (then a dense LU serves)."""
        if self._structure is None:
            return None
        try:
            return self._structure.shifted(c, 1.0)
        except np.linalg.LinAlgError:
            return None

    def _eig(self, c):
        if c not in self._seen:
            self.evaluations += 1
            reading = None
            if self._krylov and c < min(self._lowest_stable, self._krylov_failed):
                reading = self._krylov_reading(c)
            if reading is None and self._split_worth(c):
                reading = self._split_reading(c)
            self._keep(c, reading or self._full_eig(c))
        return self._seen[c]

    def _keep(self, c, reading):
        """``reading`` as the one of c, and c as the lowest chi read stable where it is."""
        self._seen[c] = reading
        if reading[0].real < 0:
            self._lowest_stable = min(self._lowest_stable, c)

    @staticmethod
    def _decided(seen, W):
        lam = seen[0]
        if not seen[2]:
            if abs(lam.real) <= seen[1]:   # ambiguous at the norm-wise level: lam's condition
                seen[1] = eigenvalue_level(W(), lam)
            seen[2] = True
        return float(lam.real), seen[1]

    def abscissa(self, c):
        return float(self._eig(c)[0].real)

    def __call__(self, c):
        return self._decided(self._eig(c), lambda: self.W0 - c * self.M)

    def split_instead(self, c):
        """Where W^(chi)'s own reading at c is within its rounding level: the slow-fast
        split's reading there, if it converges and decides (its level is that of an N x N
        problem, far below the full one's once chi ||M|| dominates), and from then on the
        split is tried at every chi (as ``eager``). None where it does not decide."""
        if (self.system is None or c <= self._split_failed
                or self._seen.get(c) is not self._full.get(c)):    # not W^(chi)'s own reading
            return None
        reading = self._split_reading(c)
        if reading is None or abs(reading[0].real) <= reading[1]:
            return None
        self._keep(c, reading)
        self._eager = True
        return float(reading[0].real), reading[1]

    def full(self, c):
        """(abscissa, level) of W^(chi) itself, from its own eigenvalues."""
        return self._decided(self._full_eig(c), lambda: self.W0 - c * self.M)

    def full_abscissa(self, c):
        return float(self._full_eig(c)[0].real)


def _fast_block_stable(sp):
    """Whether Q = -(A_f + A_f^T) is positive definite beyond what the split's rounding
    moves: a Cholesky factorisation of D^{-1/2} Q D^{-1/2} (D = diag(Q)) shifted by 2 (its
    rounding level + the Riccati residual's norm over min D). The fast block's logarithmic
    norm, and so its abscissa, is then negative. Scaled to a unit diagonal, the rounding
    level is that of Q's own entries, not of its largest one: the fast block's rows span
    the scales of chi mu_k T_j^{-1}."""
    Q = sp.fast + sp.fast.T
    np.negative(Q, out=Q)
    d = np.diag(Q).copy()
    if not d.min() > 0:
        return False
    r = 1.0 / np.sqrt(d)
    Q *= r              # in place: the order of the two products is the same as Q r r^T's
    Q *= r[:, None]
    Q[np.diag_indices_from(Q)] -= 2 * (rounding_level(Q.shape[0], 1.0)
                                       + sp.residual_norm / d.min())
    try:
        np.linalg.cholesky(Q)
    except np.linalg.LinAlgError:
        return False
    return True


def _log_scan(sa, grid, chi_min, decades_after):
    """Stability at each chi of ``grid`` until ``decades_after`` decades past the first stable
    one, or until the abscissa reaches its rounding level and the slow-fast split does not
    decide there either (:meth:`_AbscissaOracle.split_instead`; nothing can be decided
    beyond: that chi is returned as ``stop``)."""
    status, first_stable, scanned = [], None, []
    marginal0, stop = False, None
    for c in grid:
        a_, noise = sa(c)
        if abs(a_) <= noise and c > 0.0:
            # W^(chi)'s own rounding hides the sign: the slow subsystem may still show it
            a_, noise = sa.split_instead(c) or (a_, noise)
        if abs(a_) <= noise:
            if c == 0.0 and len(grid) > 1:
                # W(0) marginal (a zero mode only the coupling moves): count it as not stable
                # and go on, so the threshold is bisected in (0, first stable chi]
                marginal0 = True
                a_ = 0.0
            else:
                stop = c
                break
        status.append(a_ < 0)
        scanned.append(c)
        if a_ < 0 and first_stable is None:
            first_stable = len(status) - 1
        if first_stable is not None and c >= max(scanned[first_stable], chi_min) * 10 ** decades_after:
            break
    return status, scanned, first_stable, marginal0, stop


#: Readings a downward scan spends between an undecided chi and the stable one above it
#: (:func:`_refine_below_stable`): a count of work, the same on every machine.
DOWN_SCAN_REFINEMENTS = 4


def _refine_below_stable(sa, lo, status, scanned):
    """Between ``lo``, whose reading is undecided, and the lowest stable chi read (the last
    of ``scanned``), geometric midpoints, at most :data:`DOWN_SCAN_REFINEMENTS` of them: a
    stable one becomes the upper end, an undecided one the lower. The readings are
    appended to ``status`` and ``scanned`` (in decreasing chi, as the scan's). True where
    one is decided unstable: the crossing lies between it and the last stable one."""
    hi = scanned[-1]
    for _ in range(DOWN_SCAN_REFINEMENTS):
        mid = float(np.sqrt(lo * hi))
        a_, noise = sa(mid)
        if abs(a_) <= noise:
            lo = mid
            continue
        status.append(a_ < 0)
        scanned.append(mid)
        if not a_ < 0:
            return True
        hi = mid
    return False


def _down_scan(sa, grid):
    """Stability at each chi of the decreasing ``grid`` down to the first chi decided not
    stable, or to one below a stable chi where rounding leaves the sign undecided
    (``stop``); returned in increasing chi, as :func:`_log_scan` returns them (a marginal
    W(0) counts as not stable, as there).

    Undecided chi above every decided one are passed over: where chi ||M|| dwarfs W(0)
    (a ceiling decades above the crossing) rounding hides the top of the range, which the
    ceiling's proof covers, as it covers the range above where an upward scan stops. If the
    first decided chi is then not stable, the crossing lies in the hidden range: ``stop``
    is the lowest chi passed over.

    An undecided chi below a stable one is first refined (:func:`_refine_below_stable`):
    the readings decide more readily as chi grows, so a decided unstable chi may lie
    between the two grid points."""
    status, scanned, marginal0, stop, hidden = [], [], False, None, None
    for c in grid:
        a_, noise = sa(c)
        if abs(a_) <= noise and c != 0.0:
            if any(status):
                if not _refine_below_stable(sa, c, status, scanned):
                    stop = c
                break
            hidden = c
            continue
        if abs(a_) <= noise:
            marginal0, a_ = True, 0.0
        status.append(a_ < 0)
        scanned.append(c)
        if not a_ < 0:
            if len(status) == 1:
                stop = hidden
            break
    status, scanned = status[::-1], scanned[::-1]
    first_stable = next((i for i, st in enumerate(status) if st), None)
    return status, scanned, first_stable, marginal0, stop


def _undecided_below(scanned, stop, ceiling_from):
    """A downward scan stopped by rounding below stable chi: the threshold is at most the
    lowest stable chi it saw."""
    lo = float(scanned[0])
    return {"status": "undecided", "threshold": None, "bracket": [0.0, lo],
            "intervals": [[lo, float(scanned[-1])]], "monotone": None, "reason": (
                f"W^(chi) is decided Hurwitz at each scanned chi from {lo:.6g} to "
                f"{float(scanned[-1]):.6g} ({ceiling_from} ceiling above), but the spectral "
                f"abscissa of W^(chi) is within its rounding level at chi = "
                f"{stop:.3g}, so its sign is not decided there; the threshold lies in "
                f"[0, {lo:.6g}]")}


def _refined_intervals(sa, runs, scanned, tol, chi_min):
    """[lo, hi] of each stable run (:func:`_stable_runs`) of a scan, its lower end bisected
    where a chi decided not stable lies below it."""
    return [[float(_bisect_crossing(sa, scanned[i0 - 1], scanned[i0], tol, chi_min)
                   if i0 > 0 else scanned[i0]), float(scanned[i1])] for i0, i1 in runs]


def _stable_runs(status):
    """(first, last) index of each run of True in ``status``."""
    intervals, start = [], None
    for i, st in enumerate(status):
        if st and start is None:
            start = i
        if not st and start is not None:
            intervals.append((start, i - 1))
            start = None
    if start is not None:
        intervals.append((start, len(status) - 1))
    return intervals


def _bisect_crossing(sa, lo, hi, tol, chi_min):
    """The crossing in [lo (unstable), hi (stable)], to width ``tol * max(hi, chi_min)``
    (an absolute floor ``tol * chi_min`` when lo = 0), or to the width of the rounding band
    where the abscissa's sign is not decided, if that is wider; returns the stable end.

    Regula falsi on the spectral abscissa with the Illinois modification, which converges
    superlinearly at a simple crossing; a step that would not shrink the bracket by a
    quarter is replaced by bisection, so the bracket (lo unstable, hi stable, both
    evaluated) always holds and shrinks at least as fast as bisection every two steps.
    The bracket is inside that band once its ends' abscissae differ by less than the stable
    end's rounding level (its width is then below the level over the secant slope): the
    signs read inside it are rounding noise, and bisecting further would only buy more
    eigenvalue problems, so the bisection stops there.
    """
    f_lo, f_hi = sa.abscissa(lo), sa.abscissa(hi)
    a_lo, a_hi = f_lo, f_hi            # the abscissae themselves (Illinois halves f_lo, f_hi)
    side = 0
    while hi - lo > tol * max(hi, chi_min):
        if a_lo - a_hi <= sa(hi)[1]:
            break       # the ends' abscissae differ by less than hi's rounding level: in the band
        width = hi - lo
        mid = 0.5 * (lo + hi)
        if np.isfinite(f_lo) and np.isfinite(f_hi) and f_lo > f_hi:
            x = hi - f_hi * (hi - lo) / (f_hi - f_lo)     # f_lo >= 0 > f_hi
            # keep away from the ends, where a flat abscissa stalls the secant
            x = min(max(x, lo + 0.01 * width), hi - 0.01 * width)
        else:
            x = mid
        fx = sa.abscissa(x)
        if fx < 0:
            hi, f_hi, a_hi = x, fx, fx
            if side == -1:
                f_lo *= 0.5                 # Illinois: the stale end's weight is halved
            side = -1
        else:
            lo, f_lo, a_lo = x, fx, fx
            if side == 1:
                f_hi *= 0.5
            side = 1
        if hi - lo > 0.75 * width:          # too little progress: bisect once
            fm = sa.abscissa(mid)
            if fm < 0:
                hi, f_hi, a_hi = mid, fm, fm
            else:
                lo, f_lo, a_lo = mid, fm, fm
    return hi

