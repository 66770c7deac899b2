"""A proven lower bound on a co-design's optimum from one dual point.

The co-design of :func:`lmi.ladder.codesign.codesign`, as its interior points solve it, is

    minimise chi  subject to  T_bar W_0 + W_0^T T_bar - 2 chi (L_1 (x) I) < 0,
                              T_j >= I,  tr T_j <= tau,

with T_bar = blkdiag(T_j) (one T_j per leader, or one common T). The trace bound tau keeps
the feasible set bounded; it can be active, so it is part of the problem. For a common T
the consensus term 1 1^T (x) Y joins T_bar, with U = T + m Y >= 0 and tr U <= tau_z.

For any Z >= 0 and any feasible point, tr(Z M) <= 0, which reads

    2 chi tr(Z (L_1 (x) I)) >= sum_j tr(T_j D_j(Z)),   D_j(Z) = [W_0 Z + Z W_0^T]_jj,

the N x N diagonal blocks of W_0 Z + Z W_0^T. Take a_j >= 0 with D_j + a_j I >= 0. Then
tr(T_j (D_j + a_j I)) >= tr(D_j + a_j I), as T_j - I >= 0, and a_j tr T_j <= a_j tau, so

    chi >= sum_j (tr D_j + a_j (N - tau)) / (2 tr(Z (L_1 (x) I))).          (dual bound)

For a common T, D_T = sum_j D_j takes the place of the D_j. With the consensus term, the
coefficient of Y is D_Y = sum_jk [W_0 Z + Z W_0^T]_jk. Substituting Y = (U - T) / m, the
numerator is tr A + a (N - tau) - b tau_z, with A = D_T - D_Y / m, A + a I >= 0 and
D_Y / m + b I >= 0 (U >= 0). Without a trace bound every shift must be zero. This is weak
duality for the SDP's Lagrange dual, and an interior point's dual iterate gives such a Z.
The bound is homogeneous of degree zero in Z, so the dual's normalisation (and the solver's
scaling of the LMI) does not matter.

The proof is about the exact W_0 of the design's floats
(:func:`lmi.proofs.formation.drift_rounding`, its entrywise bound included) and the float Z
as given. Z > 0 and each shifted D_j > 0 are decided by
:func:`lmi.proofs.definite.definite_verdict`, with a bound on their formation (Higham's
gamma_n |A| |B| for each product). The numerator and denominator are bounded below and
above with their rounding. The LMI's margin that the solver posed is not used, so the bound
holds for the strict LMI itself.
"""

import enum
from dataclasses import dataclass, replace

import numpy as np

from ocp import clock
from ocp.multifloat import mf_add, mf_matmul, mf_to_float
from ocp.rounding import MULTIFLOAT_REL, UNDERFLOW_BOUND, UNIT_ROUNDOFF as U, gamma, round_up

from .definite import definite_verdict, higher_precision
from .formation import drift_rounding

__all__ = ["BoundStatus", "DualBound", "codesign_dual_bound", "relative_gap", "OPTIMUM_GAP"]

#: The largest relative gap (chi - bound) / chi of a co-design point called an optimum.
OPTIMUM_GAP = 1e-3


class BoundStatus(enum.Enum):
    """What became of a dual point."""

    #: every condition of the dual bound proven: ``value`` is a lower bound on the optimum
    PROVEN = "proven"
    #: a condition proven to fail (a D_j with a negative direction, or Z not definite)
    NOT_DUAL_FEASIBLE = "not dual feasible"
    #: a condition no precision tried could decide
    UNDECIDED = "undecided"
    #: no dual point to test (a restricted or not-begun solve)
    NO_DUAL_POINT = "no dual point"


@dataclass(frozen=True)
class DualBound:
    """A lower bound on a co-design's optimum, and how it was proven.

    Attributes
    ----------
    status : BoundStatus
    value : float or None
        The proven lower bound on chi (PROVEN only), rounded down.
    precision : str or None
        The highest precision a definiteness proof needed.
    margin : float or None
        The least proven lambda_min over Z and the D conditions, each relative to its
        matrix's largest diagonal entry.
    seconds : float
    trace_bound : float or None
        The trace bound tau of the problem the bound is about (None: none).
    detail : str
        For people: which condition failed or which solve gave the point.
    """

    status: BoundStatus
    value: float = None
    precision: str = None
    margin: float = None
    seconds: float = 0.0
    trace_bound: float = None
    detail: str = ""

    def but(self, **changes):
        """This bound with ``changes`` (:func:`dataclasses.replace`)."""
        return replace(self, **changes)

    @classmethod
    def none(cls, why):
        """No dual point (``why`` says which solve had none)."""
        return cls(BoundStatus.NO_DUAL_POINT, detail=why)

    def as_dict(self, chi=None):
        """The results.json form, with the relative gap to ``chi`` (a certified chi)."""
        return {"status": self.status.value, "value": self.value,
                "gap": relative_gap(chi, self), "precision": self.precision,
                "margin": self.margin, "trace_bound": self.trace_bound,
                "seconds": self.seconds, "detail": self.detail}


def relative_gap(chi, bound):
    """(chi - bound) / chi for a proven bound and a positive chi, else None."""
    if chi is None or bound is None or bound.status is not BoundStatus.PROVEN or not chi > 0:
        return None
    return max(0.0, (chi - bound.value) / chi)


def _mf_error(x, y, inner):
    """The entrywise error of :func:`ocp.multifloat.mf_matmul` of x and y (three terms):
    the splitting's bound per component pair, taken for the leading components' sizes."""
    return (4 * MULTIFLOAT_REL * inner * np.abs(x[0]).max(axis=1, keepdims=True)
            * np.abs(y[0]).max(axis=0, keepdims=True) + UNDERFLOW_BOUND)


def _mf_sum(blocks, errors):
    """The multi-float sum of blocks (each a three-term tuple) and its entrywise bound: the
    blocks' own bounds and each renormalisation's truncation."""
    total, err = blocks[0], errors[0]
    for b, e in zip(blocks[1:], errors[1:]):
        total = mf_add(total, b, 3)
        err = err + e + 4 * MULTIFLOAT_REL * (np.abs(total[0]) + np.abs(b[0]))
    return total, err


def _sym(parts, err):
    """(X + X^T as a symmetric three-term multi-float, entrywise bound): the upper
    triangle's sum and its mirror, exactly symmetric."""
    s = tuple(_mirrored(p) for p in mf_add(parts, tuple(p.T for p in parts), 3))
    e = err + err.T + 8 * MULTIFLOAT_REL * np.abs(s[0])
    return s, e


def _condition_blocks(parts, W_err, Z, N, m, per_leader, consensus_term):
    """The D matrices of the dual bound as symmetric three-term multi-floats with entrywise
    bounds: per leader the D_j; else D_T = sum_j D_j and, with the consensus term,
    D_Y = (E_S W_0) (Z E_S^T) + its transpose, E_S = 1^T (x) I (the block sums formed
    first, so no product of order m N is needed)."""
    n = m * N
    Zt = (Z,)
    P, E = [], []
    for j in range(m):
        rows, cols = slice(j * N, (j + 1) * N), slice(j * N, (j + 1) * N)
        x = tuple(p[rows] for p in parts)
        P.append(mf_matmul(x, (Z[:, cols],), 3))
        E.append(_mf_error(x, Zt, n)[:, cols] + W_err[rows] @ np.abs(Z[:, cols])
                 * (1 + 2 * n * U))
    if per_leader:
        return [(f"D_{j + 1}",) + _sym(P[j], E[j]) for j in range(m)]
    DT = _sym(*_mf_sum(P, E))
    if not consensus_term:
        return [("D_T",) + DT]
    R, Re = _mf_sum([tuple(p[j * N:(j + 1) * N] for p in parts) for j in range(m)],
                    [W_err[j * N:(j + 1) * N] for j in range(m)])
    C, Ce = _mf_sum([(Z[:, k * N:(k + 1) * N],) for k in range(m)],
                    [np.zeros((n, N))] * m)
    PY = mf_matmul(R, C, 3)
    EY = (_mf_error(R, C, n) + (Re @ (np.abs(C[0]) + Ce) + np.abs(R[0]) @ Ce)
          * (1 + 2 * n * U))
    DY = _sym(PY, EY)
    # A = D_T - D_Y / m and B = D_Y / m (m need not be a power of two: its rounding counted)
    B = tuple(p / m for p in DY[0])
    Be = DY[1] / m + U * np.abs(B[0]) * 2
    A, Ae = _mf_sum([DT[0], tuple(-p for p in B)], [DT[1], Be])
    return [("D_T - D_Y / m",) + _sym_of(A, Ae), ("D_Y / m", B, Be)]


def _sym_of(parts, err):
    """A symmetric multi-float exactly mirrored from its upper triangle."""
    return tuple(_mirrored(p) for p in parts), np.maximum(err, err.T)


def _mirrored(X):
    """X's upper triangle and its mirror: exactly symmetric."""
    return np.triu(X) + np.triu(X, 1).T


def _fro(E):
    """An upper bound on the Frobenius norm of an entrywise bound (the 2-norm's bound)."""
    return round_up(np.sqrt(float(np.sum(E * E))), 2 * E.size)


def _trace_lower(S, E):
    """A lower bound on tr(X) for X within E (entrywise) of the multi-float S."""
    d = sum(np.diag(p) for p in S)
    n = d.size
    return (float(np.sum(np.diag(S[0])) + sum(np.sum(np.diag(p)) for p in S[1:]))
            - gamma(n + 3 * n) * float(np.sum(np.abs(d)) + np.sum(np.abs(np.diag(S[0]))))
            - float(np.sum(np.diag(E))) * (1 + 2 * n * U))


def codesign_dual_bound(problem, design, Z, per_leader, consensus_term=False, *, trace_bound=None,
                        trace_bound_y=None, escalate=True):
    """The dual bound on the co-design's optimum from the dual point Z (see the module
    docstring), proven for the float Z and the exact W_0 of the design's floats.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
        The paper's observer, whose F_j, C_j and K the co-design keeps.
    Z : (m N, m N) array
        The dual point (the LMI's dual iterate of an interior point).
    per_leader : bool
        One T_j per leader (each D_j shifted) or a common T (their sum).
    consensus_term : bool
        The common-T co-design with the term 1 1^T (x) Y.
    trace_bound, trace_bound_y : float, optional
        tau (tr T_j <= tau) and, with the consensus term, tau_z (tr(T + m Y) <= tau_z) of
        the problem solved; None: no such bound (then no shift is allowed).
    escalate : bool
        Let the definiteness proofs escalate past double precision.

    Returns
    -------
    DualBound
        PROVEN with the bound, or why not.

    Examples
    --------
    The paper's 3 x 3 grid: any Z > 0 is a dual point of the trace-bounded co-design.

    >>> from scenarios.loader import load_scenario
    >>> from ocp import minimal_psd_riccati
    >>> from ocp.observer import design_observer
    >>> pr = load_scenario("paper_3x3").problem
    >>> d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    >>> b = codesign_dual_bound(pr, d, np.eye(pr.m * pr.N), True, trace_bound=1e3)
    >>> b.status.value, b.value < 1e-3
    ('proven', True)
    """
    t0 = clock.now()
    N, m = problem.N, problem.m
    Z = np.asarray(Z, dtype=float)
    Z = (Z + Z.T) / 2
    _, parts, E0 = drift_rounding(problem, design)
    W_err = E0 + UNDERFLOW_BOUND          # the exact W_0 within this of the parts' sum
    vz = definite_verdict(Z, escalate=escalate)
    if vz.holds is not True:
        return _failed(vz, "Z", t0)
    blocks = _condition_blocks(parts, W_err, Z, N, m, per_leader, consensus_term)
    # the trace bound each condition's shift pays (tau of U stored as tau_z + N, so that
    # N - tau = -tau_z; U's trace itself is not in the numerator)
    taus = {"D_Y / m": None if trace_bound_y is None else trace_bound_y + N}
    precision, margins = vz.precision, [vz.margin / float(np.max(np.diag(Z)))]
    terms, shifted = [], []
    for name, S, E in blocks:
        tau = taus.get(name, trace_bound)
        a, v = _shifted_verdict(S, _fro(E), tau is not None, escalate)
        if v.holds is not True:
            return _failed(v, name + (f" + {a:.2e} I" if a else ""), t0)
        if a:
            shifted.append(f"{name} + {a:.2e} I")
        precision = higher_precision(precision, v.precision)
        margins.append(v.margin / max(float(np.max(np.abs(np.diag(S[0])))), 1e-300))
        # tr(T (S + a I)) >= tr(S + a I) for T >= I, >= 0 for U >= 0, and -a tr T >= -a tau
        if name != "D_Y / m":
            terms.append(_trace_lower(S, E))
        if a:
            terms.append(a * (N - tau) * (1 + 4 * U))
    # the sum's rounding, relative to its terms (the shifts' can cancel the traces)
    numerator = float(np.sum(terms)) - gamma(len(terms) + 1) * float(np.sum(np.abs(terms)))
    denominator = _denominator_upper(design.L1, Z, N, m)
    names = [c[0] for c in blocks]
    what = (f"Z > 0 and {', '.join(names[:2])}{' ...' if len(names) > 2 else ''} >= 0 proven"
            + (f", with the trace bound's shifts ({', '.join(shifted[:2])}"
               f"{' ...' if len(shifted) > 2 else ''})" if shifted else ""))
    if not numerator > 0:
        return DualBound(BoundStatus.PROVEN, 0.0, precision, float(min(margins)),
                         clock.now() - t0, trace_bound, what + "; the numerator's lower bound is not "
                         "positive, so the bound is chi >= 0")
    value = numerator / denominator * (1 - 4 * U)
    return DualBound(BoundStatus.PROVEN, float(value), precision, float(min(margins)),
                     clock.now() - t0, trace_bound, what)


#: Shifts tried: the least safe one (:func:`_shift`), then its excess over -lambda_min
#: enlarged by this factor each time (the Cholesky test's level in the units of a matrix
#: with a wide diagonal lies above the a-priori one).
SHIFT_GROWTH, SHIFT_TRIES = 100.0, 4


def _shifted_verdict(S, e, may_shift, escalate):
    """(a, verdict): the first shift a of the tries whose S + a I is proven positive definite
    (a = 0 and S itself without ``may_shift``), else the last try's. S is a symmetric
    multi-float, ``e`` a bound on the 2-norm distance of the exact matrix to its sum."""
    Sf = _mirrored(mf_to_float(S))
    if not may_shift:
        return 0.0, definite_verdict(Sf, e, parts=S, escalate=escalate)
    a0 = _shift(Sf, e)
    w0 = max(0.0, -float(np.linalg.eigvalsh(Sf)[0]))
    eye = np.eye(Sf.shape[0])
    for k in range(SHIFT_TRIES):
        a = a0 if k == 0 else w0 + (a0 - w0) * SHIFT_GROWTH ** k
        if not a:
            v = definite_verdict(Sf, e, parts=S, escalate=escalate)
        else:       # S + a I in four terms: the shift is one more exact component
            v = definite_verdict(Sf + a * eye, e, parts=tuple(S) + (a * eye,),
                                 escalate=escalate)
        if v.holds is True:
            break
    return a, v


def _shift(S, e):
    """The least shift a >= 0 that leaves S + a I safely positive definite for every matrix
    within e of S: ten times the formation bound and the Cholesky test's rounding level
    (about gamma_{n+1} tr|S|, :mod:`lmi.proofs.definite`) above S's smallest eigenvalue
    (0 where that is already positive by as much)."""
    w = np.linalg.eigvalsh(S)
    n = S.shape[0]
    level = 10 * (e + gamma(n + 2) * (float(np.sum(np.abs(np.diag(S)))) + n * float(np.abs(w).max())))
    return max(0.0, level - float(w[0]))


def _denominator_upper(L1, Z, N, m):
    """An upper bound on 2 tr(Z (L_1 (x) I)) = 2 sum_jk L1_jk tr(Z_kj), L_1's floats exact."""
    Z4 = Z.reshape(m, N, m, N)
    traces = np.einsum("jaka->jk", Z4)                       # tr of block (j, k)
    t_abs = np.einsum("jaka->jk", np.abs(Z4))
    total = float(np.sum(L1 * traces.T))
    err = gamma(N + m * m) * float(np.sum(np.abs(L1) * t_abs.T))
    return 2 * round_up(total + err, 4)


def _failed(verdict, name, t0):
    """The bound that a failed or undecided condition leaves: none, with the reason."""
    status = (BoundStatus.NOT_DUAL_FEASIBLE if verdict.holds is False
              else BoundStatus.UNDECIDED)
    word = "proven not" if verdict.holds is False else "not proven"
    detail = f"{name} {word} positive definite ({verdict.precision}: {verdict.detail})"
    return DualBound(status, None, verdict.precision, None, clock.now() - t0,
                     detail=detail[:300])
