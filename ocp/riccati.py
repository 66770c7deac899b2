"""The smallest positive semi-definite solution of the algebraic Riccati equation.

Lemma 2 (Trentelman et al. 2001): for (A, B) stabilizable and Q PSD, the ARE

    A^T P + P A - P B R^{-1} B^T P + Q = 0                      (eq. 7)

has a smallest PSD solution P^-, and v = -R^{-1} B^T P^- x is optimal for the
free-end-point infinite-horizon LQ problem even when (A, Q) is not
detectable, as in the paper, where (Abar, Qbar) has the unobservable
direction psi_1 by construction.
"""

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ocp import clock
from .multifloat import (mf_add, mf_matmul, mf_neg, mf_solve_refined, mf_to_float, mf_transpose,
                         multifloat, unit_roundoff)
from .errors import InvalidMatrixError, NotStabilizableError, NumericalFailure, reraise_input_error
from .linalg import DEFAULT_RTOL, spectral_abscissa, unobservable_subspace
from .rounding import PSD_RTOL, pivot_floor
from .settings import DEFAULTS

__all__ = ["care_condition", "RiccatiResult", "minimal_psd_riccati", "care_residual", "care_residual_mf",
           "dual_multifloat_riccati", "newton_kleinman", "compare_with_scipy_care", "validate_are"]

#: Relative residual below which a solve is reported as accurate.
ACCURATE_RTOL = DEFAULTS.riccati_accurate_rtol
#: Above this relative residual of scipy's Schur solution the dual multi-float route is
#: tried before Newton, which converges only linearly once ||P|| approaches 1/eps
#: (docs/benchmarks.md, the Riccati table).
DUAL_FIRST_RTOL = DEFAULTS.riccati_dual_first_rtol


def validate_are(A, B, Q, R):
    """Validate and normalise the data of the ARE (7).

    Returns float arrays (A, B, Q, R) with Q and R symmetrised. Raises
    :class:`InvalidMatrixError` naming the offending matrix.
    """
    def arr(M, name):
        try:
            M = np.atleast_2d(np.asarray(M, dtype=float))
        except (TypeError, ValueError) as exc:
            raise InvalidMatrixError(f"{name} is not a real matrix: {exc}") from None
        if M.ndim != 2:
            raise InvalidMatrixError(f"{name} must be 2-D, got {M.ndim}-D")
        if not np.all(np.isfinite(M)):
            raise InvalidMatrixError(f"{name} has non-finite entries")
        return M

    A, B, Q, R = arr(A, "A"), arr(B, "B"), arr(Q, "Q"), arr(R, "R")
    n = A.shape[0]
    if A.shape != (n, n):
        raise InvalidMatrixError(f"A must be square, got shape {A.shape}")
    if B.shape[0] != n:
        raise InvalidMatrixError(f"B must have {n} rows (as A), got shape {B.shape}")
    m = B.shape[1]
    if Q.shape != (n, n):
        raise InvalidMatrixError(f"Q must be {n}x{n} (as A), got shape {Q.shape}")
    if R.shape != (m, m):
        raise InvalidMatrixError(f"R must be {m}x{m} (B has {m} columns), got shape {R.shape}")
    for M, name in ((Q, "Q"), (R, "R")):
        if not np.allclose(M, M.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(M).max())):
            raise InvalidMatrixError(f"{name} must be symmetric")
    Q, R = (Q + Q.T) / 2, (R + R.T) / 2
    qs = max(np.linalg.norm(Q, 2), 1.0)
    if np.linalg.eigvalsh(Q).min() < -1e-12 * qs * n:
        raise InvalidMatrixError("Q must be positive semi-definite")
    if np.linalg.eigvalsh(R).min() <= 1e-14 * np.linalg.norm(R, 2):
        raise InvalidMatrixError("R must be positive definite")
    return A, B, Q, R


def care_residual(A, B, Q, R, P):
    """Residual matrix A^T P + P A - P B R^{-1} B^T P + Q of eq. (7)."""
    PB = P @ B
    res = A.T @ P + P @ A - PB @ np.linalg.solve(R, PB.T) + Q
    return (res + res.T) / 2


def _rel(res, P, Q):
    den = max(np.linalg.norm(P, "fro"), np.linalg.norm(Q, "fro") * 1e-300, np.finfo(float).tiny)
    return float(np.linalg.norm(res, "fro") / den)


def newton_kleinman(A, B, Q, R, P0, maxiter=60, tol=1e-15):
    """Newton-Kleinman iteration for the stabilizing CARE solution, in defect-correction form.

    Each step solves the Lyapunov equation ``Ac^T D + D Ac = -Res(P_k)`` with
    ``Ac = A - B R^{-1} B^T P_k`` and sets ``P_{k+1} = P_k + D``. From a
    stabilizing P0 the iterates stay stabilizing and converge quadratically
    (Kleinman 1968). Stops when the relative residual falls below ``tol`` or
    stops decreasing.

    Returns
    -------
    P : ndarray
    history : list of float
        Relative residual after each iterate (the first is P0's).
    """
    P = (P0 + P0.T) / 2
    res = care_residual(A, B, Q, R, P)
    hist = [_rel(res, P, Q)]
    for _ in range(maxiter):
        if hist[-1] <= tol:
            break
        K = np.linalg.solve(R, B.T @ P)
        Ac = A - B @ K
        D = sla.solve_continuous_lyapunov(Ac.T, -res)
        D = (D + D.T) / 2
        # backtracking on the step length: rounding in ill-conditioned Lyapunov solves can
        # make a full Newton step increase the residual; never accept an increase
        for t in (1.0, 0.5, 0.25, 0.125, 0.0625):
            Pn = P + t * D
            resn = care_residual(A, B, Q, R, Pn)
            rn = _rel(resn, Pn, Q)
            if np.isfinite(rn) and rn < hist[-1]:
                break
        else:
            break   # no decrease along the Newton direction: rounding level reached
        P, res = Pn, resn
        hist.append(rn)
    return P, hist


#: numpy's extended type; on x86-64 Linux the 80-bit x87 format (eps 1.1e-19). Where it is
#: no wider than double (e.g. MSVC, Apple silicon) the extended refinement is skipped.
EXTENDED = np.longdouble
HAVE_EXTENDED = bool(np.finfo(EXTENDED).eps < np.finfo(float).eps / 100)


def extended_defect_correction(A, B, Q, R, Uo, Po, maxiter=12):
    """Newton-Kleinman on the stored P^- = U_o P_o U_o^T with residuals in extended precision.

    When ||P|| is near 1/eps (weakly controllable unstable modes), double-precision
    Newton stalls: the closed loop A - G P (G = B R^{-1} B^T) formed in double carries
    an absolute error ~eps ||G|| ||P||, larger than the loop's stability margin, so the
    Lyapunov corrections point nowhere. Here, each step

    1. rounds P = U_o X U_o^T to double (the matrix that is returned and judged),
    2. forms the full residual A^T P + P A - P G P + Q of that stored P and the closed
       loop A - G P in extended precision, projected on the observable basis U_o
       (the residual vanishes on the unobservable part in exact arithmetic),
    3. solves the Lyapunov equation A_k^T D + D A_k = -Res in double (its relative
       error is what double can do for A_k rounded once), and sets X <- X + D in
       extended precision.

    The iterate with the smallest residual of the stored P is returned.
    It takes the relative residual below double Newton's floor when ||P|| nears 1/eps.

    Returns (P, relative residual, history) with P in double precision.
    """
    L = EXTENDED
    AL, BL, QL, UL = (np.asarray(M, dtype=L) for M in (A, B, Q, Uo))
    RiL = np.asarray(np.linalg.inv(R), dtype=L)
    GL = BL @ RiL @ BL.T
    X = np.asarray(Po, dtype=L)
    best, hist = None, []
    for _ in range(maxiter + 1):
        Pl = UL @ X @ UL.T
        P = ((Pl + Pl.T) / 2).astype(float)
        PL = np.asarray(P, dtype=L)
        PB = PL @ BL
        Res = AL.T @ PL + PL @ AL - PB @ RiL @ PB.T + QL
        Res = (Res + Res.T) / 2
        rel = _rel(Res.astype(float), P, Q)
        hist.append(rel)
        if best is None or rel < best[1]:
            best = (P, rel)
        if not np.isfinite(rel) or rel <= 1e-15:
            break
        Ro = (UL.T @ Res @ UL).astype(float)
        Ak = (UL.T @ (AL - GL @ PL) @ UL).astype(float)
        try:
            D = sla.solve_continuous_lyapunov(Ak.T, -Ro)
        except (np.linalg.LinAlgError, ValueError) as exc:
            reraise_input_error(exc)
            break
        X = X + np.asarray((D + D.T) / 2, dtype=L)
        X = (X + X.T) / 2
        # Newton is not monotone here (the first step from a stalled start raised the
        # residual 1e4-fold before converging quadratically); stop only when it has
        # clearly diverged
        if rel > 1e6 * best[1]:
            break
    return best[0], best[1], hist


def _dual_care(A, G, Q):
    """Stabilizing solution X of the dual CARE ``A X + X A^T + X Q X - G = 0`` (scipy's Schur).

    For an observable (Q, A) and P the stabilizing solution of eq. (7), X = P^{-1}: multiply
    eq. (7) by X on both sides. Its closed loop -(A^T + Q X) is similar to -(A - G P)^T,
    and X stays well scaled when P is huge (weakly controllable unstable modes).
    """
    lq, Vq = np.linalg.eigh(Q)
    keep = lq > 1e-14 * max(lq.max(), 1e-300)
    X = sla.solve_continuous_are(-A.T, Vq[:, keep] * np.sqrt(lq[keep]), (G + G.T) / 2,
                                 np.eye(int(keep.sum())))
    return (X + X.T) / 2


def _mf_sym(M):
    return tuple((c + c.T) / 2 for c in M)


def care_residual_mf(A, B, Q, R, P, *, terms=2):
    """Residual of eq. (7) for a float P, formed in ``terms``-term multi-float, rounded to double.

    ``A^T P + P A - (P B) R^{-1} (P B)^T + Q`` with every product error-free up to
    ~eps**terms of its terms (:mod:`ocp.multifloat`); R^{-1} is formed in double, a
    relative perturbation of R at the rounding level. Use it where ||P|| is so large
    that the double-precision residual (:func:`care_residual`) is rounding noise.
    """
    PB = mf_matmul(P, B, terms)
    AtP = mf_matmul(A.T, P, terms)
    quad = mf_matmul(mf_matmul(PB, np.linalg.inv(R), terms), mf_transpose(PB), terms)
    res = mf_add(mf_add(AtP, mf_transpose(AtP), terms), mf_add(mf_neg(quad), Q, terms), terms)
    res = mf_to_float(res)
    return (res + res.T) / 2


_PRECISION_NAME = {2: "double-double", 3: "triple-double"}
#: dual Newton stops below this many units of roundoff (the residual's own rounding
#: is a few units), and counts as converged below CONVERGED_ULPS
CONVERGED_TOL_ULPS = DEFAULTS.dual_newton_converged_ulps
CONVERGED_ULPS = DEFAULTS.dual_newton_kept_ulps


class _DualNewton:
    """Newton on the dual CARE A_o X + X A_o^T + X Q_o X - G_o = 0, residuals in multi-float."""

    def __init__(self, Ao, Qo, Go, terms, maxiter, notes, name):
        self.Ao, self.Qo, self.Go = Ao, Qo, Go
        self.terms, self.maxiter, self.notes, self.name = terms, maxiter, notes, name

    def newton(self, X, k=None, tol=None):
        """Newton with residuals in k-term multi-float (k = 1: plain double); each Lyapunov
        correction in double. Stops at the rounding level, or once a step gains less than 2x.
        Returns ((X, relative residual, X Q_o) of the best iterate, residual history)."""
        k = self.terms if k is None else k
        tol = CONVERGED_TOL_ULPS * unit_roundoff(k) if tol is None else tol
        Ak, Qk, Gk = (multifloat(M, k) for M in (self.Ao, self.Qo, self.Go))
        X = multifloat(X, k)
        best, hist = None, []
        for _ in range(self.maxiter + 1):
            AX, XQ = mf_matmul(Ak, X, k), mf_matmul(X, Qk, k)
            F = _mf_sym(mf_add(mf_add(AX, mf_transpose(AX), k),
                               mf_add(mf_matmul(XQ, X, k), mf_neg(Gk), k), k))
            rel = float(np.linalg.norm(mf_to_float(F)) / max(np.linalg.norm(X[0]), 1e-300))
            hist.append(rel)
            if best is None or rel < best[1]:
                best = (X, rel, XQ)
            stalled = len(hist) > 2 and rel > 0.5 * hist[-2]
            if not np.isfinite(rel) or rel <= tol or stalled:
                break
            try:
                D = sla.solve_continuous_lyapunov(mf_to_float(mf_add(Ak, XQ, k)), -mf_to_float(F))
            except (np.linalg.LinAlgError, ValueError) as exc:
                reraise_input_error(exc)
                self.notes.append(f"{self.name} dual route: Lyapunov correction failed: {exc}")
                break
            X = _mf_sym(mf_add(X, (D + D.T) / 2, k))
        return best, hist

    def refine(self, X):
        """The first steps of a poor (double) start in double, where they are cheap and
        quadratic convergence carries on from 1e-11; the last ones in multi-float."""
        hist0 = []
        if not isinstance(X, tuple):
            (X1, rel1, _), hist0 = self.newton(X, 1, tol=1e-11)
            X = X1[0] if rel1 < hist0[0] else X
        best, hist = self.newton(multifloat(X, self.terms))
        return best, hist0 + hist


def dual_multifloat_riccati(A, B, Q, R, Uo, *, terms=2, X0=None, maxiter=10):
    """P^- = U_o X^{-1} U_o^T with X the dual CARE's solution, refined in multi-float arithmetic.

    For ||P^-|| beyond ~1/eps no double-precision or 80-bit iteration on P itself
    converges: the closed loop A - G P (G = B R^{-1} B^T) has entries ~||P||^{1/2} that
    cancel against P's, and the stored P needs its small (input) columns to an absolute
    accuracy of ~eps ||P||^{1/2}. The dual CARE on the observable part,

        A_o X + X A_o^T + X Q_o X - G_o = 0,   X = P_o^{-1},

    is well scaled instead (||X|| = O(1), closed loop -(A_o^T + Q_o X) with the
    primal's margin). Steps, with u the unit roundoff of ``terms`` (1.2e-32 for
    double-double, 1.5e-48 for triple-double):

    1. A_o, B_o, Q_o, G_o = U_o^T (A, B, Q, G) U_o in multi-float;
    2. X from ``X0`` or scipy's Schur solver, then Newton on the dual with its
       residual in multi-float and each Lyapunov correction in double (the dual
       Lyapunov operator is well conditioned, so each step gains ~eps); stops at ~u;
    3. Y = X^{-1} U_o^T by Rump-preconditioned refinement
       (:func:`ocp.multifloat.mf_solve_refined`), which gives every column of Y to
       its own relative accuracy, so P = U_o Y carries its small input columns;
    4. P is rounded to double with each entry taken from the smaller of its column
       and row (the smaller column is the accurate one).

    The residual of eq. (7) left this way is ~u ||P|| ||A|| relative (the dual
    residual's rounding mapped through P Res_dual P): double-double reaches 1e-10
    up to ||P|| ~ 1e21, triple-double far beyond (docs/benchmarks.md, the Riccati table).

    Parameters
    ----------
    A, B, Q, R : ndarray
        Eq. (7)'s matrices (validated by the caller).
    Uo : (n, n_o) ndarray
        Orthonormal basis of the observable subspace's complement of the unobservable one.
    terms : int
        2 (double-double) or 3 (triple-double).
    X0 : multi-float or ndarray, optional
        Start for the dual Newton iteration (a double-double X for a triple-double pass,
        or the inverse of an inaccurate primal solution). If Newton does not converge
        from it, the dual CARE is solved from scratch.

    Returns
    -------
    P : ndarray or None
        None when the dual CARE cannot be solved. Whether P is PSD and accurate is
        for the caller to check (:func:`care_residual_mf`).
    X : multi-float or None
        The dual solution.
    w_obs : ndarray or None
        Closed-loop eigenvalues on the observable part, -eig(A_o + X Q_o) (similar to
        A_o - G_o P_o when P_o = X^{-1}), computed from the well-scaled dual.
    notes : list of str

    Examples
    --------
    An unstable mode steered through an input of gain b = 1e-9: P = (1 + sqrt(1 + b^2)) / b^2,
    closed loop -sqrt(1 + b^2).

    >>> import numpy as np
    >>> A, B, Q, R = np.array([[1.0]]), np.array([[1e-9]]), np.eye(1), np.eye(1)
    >>> P, X, w_obs, notes = dual_multifloat_riccati(A, B, Q, R, np.eye(1))
    >>> b = B[0, 0]
    >>> bool(abs(P[0, 0] * b ** 2 / (1 + np.sqrt(1 + b ** 2)) - 1) < 1e-15), w_obs.real.round(12)
    (True, array([-1.]))
    >>> bool(abs(care_residual_mf(A, B, Q, R, P)[0, 0]) <= 1e-15 * P[0, 0])
    True
    """
    name = _PRECISION_NAME[terms]
    notes = []
    mm = lambda x, y: mf_matmul(x, y, terms)  # noqa: E731
    add = lambda x, y: mf_add(x, y, terms)  # noqa: E731
    UoT = Uo.T
    Ao = mm(mm(UoT, A), Uo)
    Bo = mm(UoT, B)
    Qo = _mf_sym(mm(mm(UoT, Q), Uo))
    Go = _mf_sym(mm(mm(Bo, np.linalg.inv(R)), mf_transpose(Bo)))
    u = unit_roundoff(terms)

    dual = _DualNewton(Ao, Qo, Go, terms, maxiter, notes, name)
    refine = dual.refine
    if X0 is not None:
        (X, rel, XQ), hist = refine(X0)
        if not rel <= CONVERGED_ULPS * u:
            notes.append(f"{name} dual Newton from the given start stalled at {rel:.1e}; "
                         "dual CARE from scratch")
            X0 = None
    if X0 is None:
        try:
            Xf = _dual_care(mf_to_float(Ao), mf_to_float(Go), mf_to_float(Qo))
        except (np.linalg.LinAlgError, ValueError) as exc:
            reraise_input_error(exc)
            return None, None, None, notes + [f"{name} dual route: dual CARE failed: {exc}"]
        if not np.all(np.isfinite(Xf)):
            return None, None, None, notes + [f"{name} dual route: dual CARE returned a "
                                              "non-finite X"]
        (X, rel, XQ), hist = refine(Xf)
    notes.append(f"{name} dual CARE: {len(hist) - 1} Newton steps, relative residual "
                 f"{hist[0]:.1e} -> {rel:.1e}")
    w_obs = -np.linalg.eigvals(mf_to_float(add(Ao, XQ)))
    Y, shist = mf_solve_refined(X, UoT, terms=terms, tol=8 * u)
    notes.append(f"X^-1 U_o^T by refined {name} solve: {len(shist)} steps, residual "
                 f"{shist[0]:.1e} -> {shist[-1]:.1e} (relative to |X| |Y|)")
    P = mf_to_float(mm(Uo, Y))
    if not np.all(np.isfinite(P)):
        return None, None, None, notes + [f"{name} dual route: X^-1 is not finite"]
    cn = np.linalg.norm(P, axis=0)
    P = np.where(cn[None, :] <= cn[:, None], P, P.T)
    return P, X, w_obs, notes


def _stabilizing_care(A, B, Q, R, *, schur=True, fallbacks=True, newton=True, hamiltonian=True):
    """Stabilizing solution of an observable CARE with a fallback chain.

    1. (``schur``) scipy's Schur-based solver, then Newton refinement;
    2. (``fallbacks``) if it fails or does not stabilize: a stabilizing start from the
       CARE with Q + f ||Q|| I (f = 1, 3, 10), then Newton (Kleinman's
       iteration converges from any stabilizing start); with an extended
       type available, a start whose closed loop cannot be judged in double
       (||P0|| near 1/eps) is accepted too and left to
       :func:`extended_defect_correction`;
    3. the dual CARE for X = P^{-1} (well scaled when P is huge), start P0 = X^{-1};
       when X is singular to working precision the CARE has no double-precision
       solution and the note says so;
    4. Bass's formula for a stabilizing gain, then Newton.

    With ``newton=False`` the start itself is returned, unrefined.
    """
    notes = []
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0)), "trivial", []
    stabilizes = _Stabilizes(A, B, R)
    start = None
    if schur:
        start = _schur_start(A, B, Q, R, stabilizes, notes, hamiltonian)
    for make in ((_regularised_start, _dual_start, _bass_start) if fallbacks else ()):
        if start is not None:
            break
        start = make(A, B, Q, R, stabilizes, notes)
    if start is None:
        return None, "failed", notes
    method, P0 = start
    if not newton:
        return P0, method, notes
    P, hist = newton_kleinman(A, B, Q, R, P0)
    notes.append(f"Newton-Kleinman: {len(hist) - 1} steps, relative residual "
                 f"{hist[0]:.1e} -> {hist[-1]:.1e}")
    return P, method + "+newton", notes


class _Stabilizes:
    """P -> whether A - B R^{-1} B^T P is Hurwitz (False for a non-finite P)."""

    def __init__(self, A, B, R):
        self.A, self.B, self.R = A, B, R

    def __call__(self, P):
        if not np.all(np.isfinite(P)):
            return False
        return spectral_abscissa(self.A - self.B @ np.linalg.solve(self.R, self.B.T @ P)) < 0


#: Largest condition number of R for which the start comes from the Hamiltonian's Schur form
#: (which forms B R^{-1} B^T) rather than from scipy's QZ of the extended pencil.
HAMILTONIAN_R_COND = 1e4


def _hamiltonian_schur_start(A, B, Q, R, stabilizes, notes):
    """P0 = U21 U11^{-1} from the ordered real Schur form of H = [[A, -G], [-Q, -A^T]],
    G = B R^{-1} B^T, its n stable eigenvalues first.

    One real Schur decomposition of order 2n: several times cheaper than scipy's QZ of the
    (2n + m) extended pencil, which it replaces where R is well conditioned (forming G is
    then harmless); Newton-Kleinman refines either start. None (with a note) when H does not
    have exactly n eigenvalues in the open left half-plane or U11 is singular.
    """
    n = A.shape[0]
    if np.linalg.cond(R) > HAMILTONIAN_R_COND:
        return None
    G = B @ np.linalg.solve(R, B.T)
    H = np.block([[A, -(G + G.T) / 2], [-Q, -A.T]])
    try:
        _, Z, sdim = sla.schur(H, output="real", sort="lhp")
        if sdim != n:
            notes.append(f"Hamiltonian has {sdim} stable eigenvalues, not {n}")
            return None
        P0 = np.linalg.solve(Z[:n, :n].T, Z[n:, :n].T).T
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        notes.append(f"Hamiltonian Schur start failed: {exc}")
        return None
    P0 = (P0 + P0.T) / 2
    if stabilizes(P0):
        return "hamiltonian-schur", P0
    notes.append("the Hamiltonian's stable invariant subspace gave a non-stabilizing P")
    return None


def _schur_start(A, B, Q, R, stabilizes, notes, hamiltonian=True):
    start = _hamiltonian_schur_start(A, B, Q, R, stabilizes, notes) if hamiltonian else None
    if start is not None:
        return start
    try:
        P0 = sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        notes.append(f"scipy CARE failed: {exc}")
        return None
    if stabilizes(P0):
        return "scipy-schur", P0
    notes.append("scipy CARE returned a non-stabilizing solution")
    return None


def _regularised_start(A, B, Q, R, stabilizes, notes):
    """A stabilizing start from the CARE with Q + f ||Q|| I (f = 1, 3, 10), one continuation
    step towards Q; with an extended type, an unverifiable start (||P0|| near 1/eps) too.

    On ill-conditioned grids scipy can find no finite solution at f = 1 and one at f = 3, and
    Newton from the regularised start straight to Q can stall where the continuation step
    through Q + 0.1 f ||Q|| I does not.
    """
    n = A.shape[0]
    q = max(np.linalg.norm(Q, 2), 1.0)
    for f in (1.0, 3.0, 10.0):
        try:
            P0 = sla.solve_continuous_are(A, B, Q + f * q * np.eye(n), R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            reraise_input_error(exc)
            notes.append(f"regularised CARE (Q + {f:g} ||Q|| I) failed: {exc}")
            continue
        if stabilizes(P0):
            P1, _ = newton_kleinman(A, B, Q + 0.1 * f * q * np.eye(n), R, P0)
            if stabilizes(P1):
                P0 = P1
            return "regularised-start", P0
        if HAVE_EXTENDED and np.all(np.isfinite(P0)):
            # with ||P0|| near 1/eps the eigenvalues of A - G P0 are themselves at rounding
            # level; the extended-precision defect correction can converge from such starts,
            # and the final checks decide
            notes.append(f"regularised start (Q + {f:g} ||Q|| I) not verified stabilizing in "
                         f"double (||P0|| = {np.linalg.norm(P0, 2):.1e}); left to the "
                         "extended-precision refinement")
            return "regularised-start-unverified", P0
        notes.append(f"regularised CARE (Q + {f:g} ||Q|| I) does not stabilize")
    return None


def _dual_start(A, B, Q, R, stabilizes, notes):
    """P0 = X^{-1} from the dual CARE (-A^T)^T X + X (-A^T) - X Q X + B R^{-1} B^T = 0, whose
    stabilizing solution has closed loop -(A^T + Q X) ~ -(A - G P)^T (Hurwitz iff P's is).
    It stays well scaled when P is huge (weakly controllable unstable modes)."""
    n = A.shape[0]
    try:
        X = _dual_care(A, B @ np.linalg.solve(R, B.T), Q)
        lx = np.linalg.eigvalsh(X)
        floor_x = pivot_floor(n, lx[-1])
        if lx[0] > floor_x:
            P0 = np.linalg.inv(X)
            if stabilizes(P0):
                return "dual-start", (P0 + P0.T) / 2
            notes.append("dual CARE start P = X^{-1} does not stabilize numerically")
        else:
            notes.append(
                f"no start in double from the dual CARE: X = P^-1 has "
                f"lambda_min(X) = {lx[0]:.1e} at the rounding level of ||X|| = {lx[-1]:.1e}, so "
                f"||P|| >= {1 / floor_x:.1e} if it exists (some unstable modes are nearly "
                "uncontrollable; leaders near them would shrink P)")
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        notes.append(f"dual CARE failed: {exc}")
    return None


def _bass_start(A, B, Q, R, stabilizes, notes):
    """Bass's stabilizing gain K = B^T Z^{-1}, realised as a start P0 by one Lyapunov solve."""
    n = A.shape[0]
    beta = max(spectral_abscissa(A), 0.0) + 1.0
    Z = sla.solve_continuous_lyapunov(A + beta * np.eye(n), 2 * B @ B.T)
    K0 = B.T @ np.linalg.inv(Z)
    Ac = A - B @ K0
    if spectral_abscissa(Ac) < 0:
        P0 = sla.solve_continuous_lyapunov(Ac.T, -(Q + K0.T @ R @ K0))
        return "bass-start", (P0 + P0.T) / 2
    notes.append("Bass's stabilizing gain did not stabilize numerically")
    return None


@dataclass
class RiccatiResult:
    """Result of :func:`minimal_psd_riccati`.

    Attributes
    ----------
    P : ndarray
        The smallest PSD solution P^- (None if the solve failed).
    status : str
        "optimal" (relative residual <= 1e-10, P PSD, observable part
        stabilized), "inaccurate" or "failed".
    message : str
    residual, relative_residual : float
        ||Res(P)||_F and ||Res(P)||_F / ||P||_F for the full equation (7), formed in
        double, or in the dual route's multi-float precision when P came from it.
    unobservable_basis : ndarray, shape (n, k)
        Orthonormal basis of the unobservable subspace of (Q, A).
    unobservable_eigenvalues : ndarray
        Eigenvalues of A restricted to that subspace.
    closed_loop_eigenvalues : ndarray
        Eigenvalues of A - B R^{-1} B^T P, sorted by decreasing real part (for the
        dual route: those of the similar dual closed loop and of A on U_n).
    gain : ndarray
        K = R^{-1} B^T P, so v = -K x.
    unique_psd : bool
        Whether P^- is the only PSD solution (see Notes of minimal_psd_riccati).
    uniqueness_detail : str
    min_eigenvalue : float
        Smallest eigenvalue of P (PSD check).
    method : str
    notes : list of str
    seconds : float
    rank_decision : str or None
        Set where the unobservable subspace was a grey-zone decision: what was decided again
        and which decision was kept (see :func:`minimal_psd_riccati`).
    condition : float or None
        An estimate of the relative condition number of P^- on the observable part (Byers,
        Kenney-Hewer; :func:`care_condition`): a relative change eps in the data can move P
        by about ``condition`` eps.
    """

    P: np.ndarray
    status: str
    message: str
    residual: float
    relative_residual: float
    unobservable_basis: np.ndarray
    unobservable_eigenvalues: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    gain: np.ndarray
    unique_psd: bool
    uniqueness_detail: str
    min_eigenvalue: float
    method: str
    notes: list = field(default_factory=list)
    seconds: float = 0.0
    rank_decision: str = None
    condition: float = None

    @property
    def unobservable_dim(self):
        return int(self.unobservable_basis.shape[1])

    @property
    def success(self):
        return self.status == "optimal"


def _check_stabilizable(A, B, rtol):
    """Uncontrollable eigenvalues of (A, B) in the closed right half-plane.

    The orthogonal complement of the controllable subspace is the
    unobservable subspace of (B^T, A^T); A restricted to it (in the dual
    sense) carries the uncontrollable modes. No Krylov matrix is formed.
    Both decisions are norm-relative, and a matrix whose entries span many decades makes
    its norm a poor yardstick, so the test is repeated on the balanced pair
    (D^-1 A D, D^-1 B), D an exact power-of-two diagonal similarity (LAPACK gebal), under
    which stabilizability does not change; a mode counts as not stabilizable only when both
    coordinates say so (the solution is verified a posteriori either way).
    """
    bad = _uncontrollable_rhp(A, B, rtol)
    if not bad:
        return bad
    _, (d, _) = sla.matrix_balance(A, permute=False, separate=True)
    if np.all(d == 1.0):
        return bad
    bad_b = _uncontrollable_rhp(A * (1.0 / d)[:, None] * d[None, :], B / d[:, None], rtol)
    return bad if len(bad_b) else []


def _uncontrollable_rhp(A, B, rtol):
    Nuc = unobservable_subspace(A.T, B.T, rtol=rtol)
    if Nuc.shape[1] == 0:
        return []
    w = np.linalg.eigvals(Nuc.T @ A.T @ Nuc)
    scale = max(np.linalg.norm(A, 2), 1.0)
    return [complex(z) for z in w if z.real >= -rtol * scale]


def minimal_psd_riccati(A, B, Q, R, *, rtol=DEFAULT_RTOL, check=False):
    """Smallest real symmetric PSD solution P^- of the ARE (eq. 7).

    Solves ``A^T P + P A - P B R^{-1} B^T P + Q = 0`` for the smallest PSD P
    (Lemma 2), which is the value matrix of the infinite-horizon problem
    ``min 1/2 int (v^T R v + x^T Q x) dt`` with free end point.

    Method: the unobservable subspace N of (Q, A) is computed by an
    orthogonal subspace recursion (:func:`ocp.linalg.unobservable_subspace`).
    In an orthonormal basis [U_o, U_n] with span(U_n) = N the system is block
    triangular, the cost sees only the observable coordinates, and
    ``P^- = U_o P_o U_o^T`` where P_o is the stabilizing solution of the
    observable CARE (A_o, B_o, Q_o, R), found in this order, the most accurate
    candidate kept:

    1. scipy's Schur method, refined by Newton-Kleinman;
    2. if the Schur solution's relative residual exceeds 1e-8 (an ill-conditioned
       CARE, ||P|| large), before Newton, or if 1. leaves more than 1e-10 or
       fails: P_o = X^{-1} from the dual CARE in double-double, if needed
       triple-double, arithmetic (:func:`dual_multifloat_riccati`, residual judged
       in that precision);
    3. only if no candidate exists yet: stabilizing starts from regularised
       CAREs, the dual CARE or Bass's gain, then Newton;
    4. a primal candidate still above 1e-10: :func:`extended_defect_correction`
       with residuals in extended precision.

    The closed loop
    keeps the modes on N exactly, e.g. the paper's zero eigenvalue along psi_1.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    Q : (n, n) array_like, symmetric PSD
    R : (m, m) array_like, symmetric positive definite
    rtol : float
        Relative tolerance of the rank decisions (scaled by ||A||, ||Q||).
    check : bool
        Raise :class:`NumericalFailure` instead of returning a result whose
        status is not "optimal".

    Returns
    -------
    RiccatiResult

    Raises
    ------
    InvalidMatrixError
        Wrong shapes, non-finite, non-symmetric Q/R, Q not PSD, R not PD.
    NotStabilizableError
        (A, B) is not stabilizable (Lemma 2 needs stabilizability).

    Notes
    -----
    Existence: (A, B) stabilizable and Q PSD. Uniqueness among PSD solutions:
    every PSD solution P satisfies P h = 0 for unobservable eigenvectors h
    with Re(lambda) <= 0 (sandwich eq. 7 with h: 2 Re(lambda) h^*Ph =
    |R^{-1/2} B^T P h|^2 >= 0, and Lemma 4 for Re(lambda) = 0), while
    unobservable modes with Re(lambda) > 0 can be either kept or reflected.
    Hence P^- is the unique PSD solution iff no unobservable eigenvalue lies
    in the open right half-plane (Kucera 1972; Lancaster & Rodman 1995,
    Ch. 9).

    References
    ----------
    H. L. Trentelman, A. A. Stoorvogel, M. Hautus, Control Theory for Linear
    Systems, Springer 2001. D. Kleinman, IEEE TAC 13 (1968) 114-115.

    Examples
    --------
    An integrator that the cost does not see (Q = 0 on it) keeps its zero mode:

    >>> import numpy as np
    >>> from ocp import minimal_psd_riccati, care_residual
    >>> A = np.array([[0., 1.], [0., 0.]]); B = np.array([[0.], [1.]])
    >>> Q = np.diag([0., 1.]); R = np.eye(1)
    >>> res = minimal_psd_riccati(A, B, Q, R)
    >>> res.status, res.unobservable_dim
    ('optimal', 1)
    >>> bool(np.linalg.norm(care_residual(A, B, Q, R, res.P)) < 1e-12)
    True
    """
    t0 = clock.now()
    A, B, Q, R = validate_are(A, B, Q, R)
    bad = _check_stabilizable(A, B, rtol)
    if bad:
        raise NotStabilizableError(
            "(A, B) is not stabilizable: uncontrollable eigenvalue(s) "
            + ", ".join(f"{z.real:.6g}{z.imag:+.6g}j" for z in bad)
            + " in the closed right half-plane; add inputs acting on those modes")
    _, (d, _) = sla.matrix_balance(A, permute=False, separate=True)
    if np.all(d == 1.0):
        return _minimal_psd(A, B, Q, R, rtol, check, t0)
    # x = D y with D = diag(d) an exact power-of-two similarity (LAPACK gebal): every rank and
    # stability decision below is relative to a norm, and entries spanning many decades make
    # such a norm meaningless; P_y = D P_x D, so P_x is the smallest PSD solution exactly when
    # P_y is
    res = _minimal_psd(A * (1.0 / d)[:, None] * d[None, :], B / d[:, None],
                       Q * d[:, None] * d[None, :], R, rtol, False, t0)
    res = _unbalanced(res, d, A, B, Q, R, clock.now() - t0)
    if check and res.status != "optimal":
        raise NumericalFailure(res.message)
    return res


def _observable_condition(A, B, Q, R, P, Un):
    """:func:`care_condition` on the observable part (where P^- is the stabilizing solution),
    None for a non-finite P."""
    if not np.all(np.isfinite(P)) or Un.shape[1] == A.shape[0]:
        return None
    Uo = sla.qr(Un, mode="full")[0][:, Un.shape[1]:] if Un.shape[1] else np.eye(A.shape[0])
    return care_condition(Uo.T @ A @ Uo, Uo.T @ B, Uo.T @ Q @ Uo, R, Uo.T @ P @ Uo)


def _unbalanced(res, d, A, B, Q, R, seconds):
    """The :class:`RiccatiResult` of the balanced problem (x = D y) in the original x."""
    notes = res.notes + [f"solved on the balanced system (diagonal scaling 2^{np.log2(d.min()):.0f}"
                         f" .. 2^{np.log2(d.max()):.0f})"]
    Un = np.linalg.qr(d[:, None] * res.unobservable_basis)[0] if res.unobservable_dim else \
        res.unobservable_basis
    if res.P is None:
        return dataclasses.replace(res, unobservable_basis=Un, notes=notes, seconds=seconds)
    P = res.P / d[:, None] / d[None, :]
    P = (P + P.T) / 2
    if res.method.startswith("dual"):
        terms = 3 if "triple" in res.method else 2
        resid = care_residual_mf(A, B, Q, R, P, terms=terms)
    else:
        resid = care_residual(A, B, Q, R, P)
    rel = _rel(resid, P, Q)
    min_eig = float(np.linalg.eigvalsh(P).min())
    problems = [m for m in res.message.split("; ") if res.status != "optimal"
                and not m.startswith("relative residual") and not m.startswith("P has")]
    if rel > ACCURATE_RTOL:
        problems.append(f"relative residual {rel:.2e} > {ACCURATE_RTOL:.0e}")
    if min_eig < -PSD_RTOL * max(np.linalg.norm(P, 2), 1e-300):
        problems.append(f"P has a negative eigenvalue {min_eig:.2e}")
    status = "optimal" if not problems else "inaccurate"
    return dataclasses.replace(
        res, P=P, status=status, message="; ".join(problems) or "smallest PSD solution found",
        residual=float(np.linalg.norm(resid, "fro")), relative_residual=rel,
        unobservable_basis=Un, gain=res.gain / d[None, :], min_eigenvalue=min_eig, notes=notes,
        seconds=seconds,
        condition=(_observable_condition(A, B, Q, R, P, Un) if res.condition is not None
                   else None))


#: The rank tolerance of the second, strict decision about the unobservable subspace.
STRICT_RTOL = 100 * np.finfo(float).eps


def _minimal_psd(A, B, Q, R, rtol, check, t0):
    """:func:`minimal_psd_riccati` on validated, stabilizable data.

    The unobservable subspace is a rank decision. Where it puts an anti-stable mode that Q
    weights above its rounding level (the tolerance's grey zone) into the subspace, P^- would
    leave that mode uncontrolled at an infinite cost; the decision is then taken again with
    the strict tolerance ``STRICT_RTOL``, and the result kept whose P is PSD, accurate and
    stabilizes what Q sees. The result's ``rank_decision`` says what happened.
    """
    split = _ObservableSplit(A, B, Q, rtol)
    res = _solve_split(A, B, Q, R, split, t0)
    grey = split.grey_modes(A, Q)
    if grey:
        strict = _ObservableSplit(A, B, Q, STRICT_RTOL)
        why = (f"ambiguous: {len(grey)} anti-stable mode(s) of the unobservable subspace at "
               f"rtol {rtol:.0e} that Q weights above its rounding (relative weight "
               f"{max(grey):.1e}), so leaving them uncontrolled costs infinitely much")
        if strict.Un.shape[1] < split.Un.shape[1]:
            res_s = _solve_split(A, B, Q, R, strict, t0)
            keep = res_s if res_s.status == "optimal" or res.status != "optimal" else res
            which = "the strict" if keep is res_s else "the first"
            res = dataclasses.replace(keep, rank_decision=(
                f"{why}; decided again at rtol {STRICT_RTOL:.0e} (unobservable dimension "
                f"{split.Un.shape[1]} -> {strict.Un.shape[1]}): kept {which} decision"),
                notes=keep.notes + [why])
        else:
            res = dataclasses.replace(res, rank_decision=why + "; the strict tolerance "
                                      "decides the same", notes=res.notes + [why])
    if check and res.status != "optimal":
        raise NumericalFailure(res.message)
    return res


def _solve_split(A, B, Q, R, split, t0):
    """The candidates of every route on the observable part of ``split``, judged."""
    pool = _CandidatePool(A, B, Q, R, split.Uo)
    _schur_newton_candidates(pool, split, R)
    if pool.best_rel > ACCURATE_RTOL and not pool.tried_dual and split.Ao.size:
        pool.dual_route()
    if pool.P is None:   # the double-precision start chain, then the 80-bit correction below
        Po, how, fnotes = _stabilizing_care(split.Ao, split.Bo, split.Qo, R, schur=False)
        pool.notes += fnotes
        if Po is not None:
            pool.consider(*pool.lift(Po), how)
    if pool.best_rel > ACCURATE_RTOL and np.isfinite(pool.best_rel) and pool.w_obs is None:
        _extended_candidate(pool)
    return _result(pool, split, R, clock.now() - t0)


#: A mode's weight ||Q v|| / (||Q|| ||v||) above this is not rounding.
GREY_WEIGHT = 100 * np.finfo(float).eps


class _ObservableSplit:
    """The orthonormal basis [U_o, U_n] of (Q, A)'s unobservable subspace, the observable
    part (A_o, B_o, Q_o) and the uniqueness verdict among PSD solutions."""

    def __init__(self, A, B, Q, rtol):
        n = A.shape[0]
        self.n = n
        self.Un = unobservable_subspace(A, Q, rtol=rtol)
        k = self.Un.shape[1]
        self.Uo = sla.qr(self.Un, mode="full")[0][:, k:] if k else np.eye(n)
        Uo = self.Uo
        self.Ao, self.Bo = Uo.T @ A @ Uo, Uo.T @ B
        Qo = Uo.T @ Q @ Uo
        self.Qo = (Qo + Qo.T) / 2
        a_scale = max(np.linalg.norm(A, 2), 1.0)
        self.w_un = np.linalg.eigvals(self.Un.T @ A @ self.Un) if k else np.zeros(0)
        n_anti = int(np.sum(self.w_un.real > rtol * a_scale))
        if n_anti:
            self.unique, self.detail = False, (
                f"{n_anti} unobservable eigenvalue(s) in the open right half-plane: "
                "other PSD solutions exist (reflect those modes)")
        else:
            self.unique, self.detail = True, (
                "unique: every unobservable eigenvalue has Re <= 0, so every PSD "
                "solution vanishes on the unobservable subspace")
        self.rtol, self.a_scale = rtol, a_scale

    def grey_modes(self, A, Q):
        """Relative Q-weights of the anti-stable modes of A on the unobservable subspace that Q
        weights above its rounding level (an exactly unobservable mode has Q v = 0)."""
        k = self.Un.shape[1]
        if k == 0:
            return []
        w, Y = np.linalg.eig(self.Un.T @ A @ self.Un)
        q = max(np.linalg.norm(Q, 2), np.finfo(float).tiny)
        out = []
        for lam, y in zip(w, Y.T):
            if lam.real > self.rtol * self.a_scale:
                v = self.Un @ y
                weight = float(np.linalg.norm(Q @ v) / (q * np.linalg.norm(v)))
                if weight > GREY_WEIGHT:
                    out.append(weight)
        return out


class _CandidatePool:
    """Candidate solutions P of the full ARE; the most accurate one is kept.

    A candidate is (relative residual, P, P_o, residual matrix, method, observable closed-loop
    eigenvalues or None); ``notes`` records what each route did.
    """

    def __init__(self, A, B, Q, R, Uo):
        self.A, self.B, self.Q, self.R, self.Uo = A, B, Q, R, Uo
        self.best_rel, self.P, self.Po, self.resid, self.method, self.w_obs = (
            np.inf, None, None, None, "failed", None)
        self.best_stable = False
        self.notes = []
        self.tried_dual = False
        self.dual_X = None

    def _stable(self, Po_, w_obs):
        """Whether the candidate's observable closed loop is Hurwitz: on the observable part
        the smallest PSD solution is the stabilizing one, so a candidate that is not is
        another solution of the equation, however small its residual."""
        if w_obs is not None:
            return bool(w_obs.size == 0 or np.max(w_obs.real) < 0)
        Ao, Bo = self.Uo.T @ self.A @ self.Uo, self.Uo.T @ self.B
        return bool(Ao.size == 0 or spectral_abscissa(Ao - Bo @ np.linalg.solve(self.R, Bo.T @ Po_)) < 0)

    def consider(self, P, rel, resid, how, w_obs=None):
        """Keep the candidate if it beats the best: a stabilizing one beats any that is not,
        then the smaller relative residual."""
        Po_ = self.Uo.T @ P @ self.Uo
        Po_ = (Po_ + Po_.T) / 2
        stable = self._stable(Po_, w_obs) if np.all(np.isfinite(Po_)) else False
        if (not stable, rel) < (not self.best_stable, self.best_rel):
            self.best_rel, self.P, self.Po, self.resid, self.method, self.w_obs = (
                rel, P, Po_, resid, how, w_obs)
            self.best_stable = stable

    def lift(self, Po_):
        """P = U_o P_o U_o^T, its residual and relative residual."""
        P = self.Uo @ Po_ @ self.Uo.T
        P = (P + P.T) / 2
        resid = care_residual(self.A, self.B, self.Q, self.R, P)
        rel = _rel(resid, P, self.Q) if np.linalg.norm(P) > 0 else float(np.linalg.norm(resid))
        return P, rel, resid

    def dual_route(self, P_start=None, terms_tried=(2, 3)):
        """||P|| near or beyond 1/eps: the dual in double-double (the only route once no
        double-precision start exists), in triple-double if that is not enough. An inaccurate
        primal solution's inverse saves the dual CARE's Schur solve; a later call with
        ``P_start=None`` goes on from the dual solution of the call before."""
        self.tried_dual = True
        X_prev = self.dual_X
        if P_start is not None:
            try:
                X_prev = np.linalg.inv(P_start)
                X_prev = (X_prev + X_prev.T) / 2
            except np.linalg.LinAlgError:
                X_prev = None
        A, B, Q, R = self.A, self.B, self.Q, self.R
        for terms in terms_tried:
            Pm, X_prev, w_m, mnotes = dual_multifloat_riccati(A, B, Q, R, self.Uo, terms=terms,
                                                              X0=X_prev)
            self.dual_X = X_prev
            self.notes.extend(mnotes)
            if Pm is None:
                return
            resid_m = care_residual_mf(A, B, Q, R, Pm, terms=terms)
            rel_m = _rel(resid_m, Pm, Q)
            self.notes.append(f"{_PRECISION_NAME[terms]} dual route: relative residual "
                              f"{rel_m:.1e} (formed in {_PRECISION_NAME[terms]})")
            self.consider(Pm, rel_m, resid_m, f"dual-{_PRECISION_NAME[terms]}", w_m)
            if self.best_rel <= ACCURATE_RTOL:
                return


def _schur_newton_candidates(pool, split, R):
    """A Schur solution on the observable part, refined by Newton-Kleinman; the dual route
    first when its residual says the CARE is ill-conditioned. The Hamiltonian's Schur form
    gives the start where it can; where that route ends inaccurate or not stabilizing, it is
    repeated from scipy's QZ of the extended pencil."""
    _schur_newton_route(pool, split, R, hamiltonian=True)
    if (pool.best_rel > ACCURATE_RTOL or not pool.best_stable) and \
            pool.method.startswith(("hamiltonian", "dual")):
        pool.notes.append("the Hamiltonian Schur start did not end accurate and stabilizing: "
                          "again from scipy's QZ start")
        _schur_newton_route(pool, split, R, hamiltonian=False)


def _schur_newton_route(pool, split, R, hamiltonian):
    Ao, Bo, Qo = split.Ao, split.Bo, split.Qo
    P0o, how, snotes = _stabilizing_care(Ao, Bo, Qo, R, fallbacks=False, newton=False,
                                         hamiltonian=hamiltonian)
    pool.notes += snotes
    rel0 = 0.0
    if P0o is not None and Ao.size:
        rel0 = _rel(care_residual(Ao, Bo, Qo, R, P0o), P0o, Qo)
        if rel0 > DUAL_FIRST_RTOL:
            # an ill-conditioned CARE: where ||P|| is large, Newton crawls at the rounding
            # level, so the double-double dual route goes first
            pool.notes.append(f"the Schur start ({how}) has relative residual {rel0:.1e} > "
                              f"{DUAL_FIRST_RTOL:.0e}: dual route first")
            pool.dual_route(P0o, terms_tried=(2,))
    if P0o is not None and (pool.best_rel > ACCURATE_RTOL or not pool.best_stable):
        # Kleinman's iteration keeps a stabilizing start stabilizing
        Po, hist = newton_kleinman(Ao, Bo, Qo, R, P0o) if Ao.size else (P0o, [0.0])
        pool.notes.append(f"Newton-Kleinman: {len(hist) - 1} steps, relative residual "
                          f"{hist[0]:.1e} -> {hist[-1]:.1e}")
        pool.consider(*pool.lift(Po), how + "+newton")
        if rel0 > DUAL_FIRST_RTOL and (pool.best_rel > ACCURATE_RTOL or not pool.best_stable):
            # triple-double costs several double-double routes: only where double Newton,
            # a few Lyapunov solves, did not reach the target either
            pool.dual_route(terms_tried=(3,))


def _extended_candidate(pool):
    """A primal candidate stalled above the target: defect correction in 80-bit precision."""
    if not HAVE_EXTENDED:
        pool.notes.append(f"double-precision Newton stalled at {pool.best_rel:.1e}; no extended "
                          "precision type on this platform to refine further")
        return
    A, B, Q, R = pool.A, pool.B, pool.Q, pool.R
    Pe, rel_e, hist = extended_defect_correction(A, B, Q, R, pool.Uo, pool.Po)
    pool.notes.append(f"double-precision Newton stalled at {pool.best_rel:.1e}; extended-precision "
                      f"defect correction: {len(hist) - 1} steps, best {rel_e:.1e}")
    resid_e = care_residual(A, B, Q, R, Pe)
    pool.consider(Pe, _rel(resid_e, Pe, Q), resid_e, pool.method + "+extended-newton")


def _result(pool, split, R, seconds):
    """The kept candidate judged a posteriori: residual, PSD-ness, stable observable loop."""
    n, notes, method = split.n, pool.notes, pool.method
    if pool.P is None:
        return RiccatiResult(None, "failed", "; ".join(notes), np.inf, np.inf, split.Un,
                             split.w_un, np.full(n, np.nan), None, split.unique, split.detail,
                             np.nan, method, notes, seconds)
    P, Po, rel_res, w_obs = pool.P, pool.Po, pool.best_rel, pool.w_obs
    A, B = pool.A, pool.B
    Ao, Bo = split.Ao, split.Bo
    abs_res = float(np.linalg.norm(pool.resid, "fro"))
    K = np.linalg.solve(R, B.T @ P)
    if w_obs is None:
        w_cl = np.linalg.eigvals(A - B @ K)
    else:
        # A - G P is block triangular in [U_o, U_n]; with ||P|| ~ 1/eps its eigenvalues in
        # double are noise, so the observable block's come from the similar dual closed loop
        w_cl = np.concatenate([w_obs, split.w_un])
    w_cl = w_cl[np.argsort(-w_cl.real)]
    min_eig = float(np.linalg.eigvalsh(P).min()) if n else 0.0
    p_scale = max(np.linalg.norm(P, 2), 1e-300)
    if not Ao.size:
        obs_stable = True
    elif w_obs is not None:
        obs_stable = bool(np.max(w_obs.real) < 0)
    else:
        obs_stable = bool(spectral_abscissa(Ao - Bo @ np.linalg.solve(R, Bo.T @ Po)) < 0)
    problems = []
    if rel_res > ACCURATE_RTOL:
        problems.append(f"relative residual {rel_res:.2e} > {ACCURATE_RTOL:.0e}")
    if min_eig < -PSD_RTOL * p_scale:
        problems.append(f"P has a negative eigenvalue {min_eig:.2e}")
    if not obs_stable:
        problems.append("observable part of the closed loop is not Hurwitz")
    status = "optimal" if not problems else "inaccurate"
    msg = "; ".join(problems) if problems else "smallest PSD solution found"
    # the sensitivity on the observable part, where P^- is the stabilizing solution (inf
    # where the closed loop formed in double is not Hurwitz, as for a P near 1/eps)
    cond = _observable_condition(A, B, pool.Q, R, P, split.Un) if obs_stable else None
    return RiccatiResult(P, status, msg, abs_res, rel_res, split.Un, split.w_un, w_cl, K,
                         split.unique, split.detail, min_eig, method, notes, seconds,
                         condition=cond)


class _Lyapunov:
    """Omega(X) = Ac^T X + X Ac and its adjoint Ac X + X Ac^T, inverted on one real Schur form
    of Ac (LAPACK trsyl): each solve costs two products and a triangular Sylvester solve."""

    def __init__(self, Ac):
        self.T, self.U = sla.schur(Ac, output="real")

    def _solve(self, C, trana, tranb):
        Ct = self.U.T @ C @ self.U
        X, scale, info = sla.lapack.dtrsyl(self.T, self.T, Ct, trana=trana, tranb=tranb)
        if info < 0:
            raise NumericalFailure(f"trsyl failed (info {info})")
        return self.U @ (X / scale) @ self.U.T

    def inv(self, C):
        return self._solve(C, "T", "N")

    def inv_adjoint(self, C):
        return self._solve(C, "N", "T")


def _operator_norm(op, adjoint, n, rng, iterations, rtol=1e-3):
    """||op||_2 in the Frobenius inner product, by power iteration on adjoint(op(.)) from a
    seeded random symmetric start (a lower bound that converges from below), at most
    ``iterations`` steps, stopping once a step raises the estimate by less than ``rtol`` of
    it."""
    Z = rng.normal(size=(n, n))
    Z = (Z + Z.T) / 2
    Z /= np.linalg.norm(Z)
    est = 0.0
    for _ in range(iterations):
        Y = op(Z)
        prev, est = est, float(np.linalg.norm(Y))
        if est - prev <= rtol * est:
            break
        Z = adjoint(Y)
        nz = np.linalg.norm(Z)
        if not np.isfinite(nz) or nz == 0:
            return est if np.isfinite(est) else np.inf
        Z /= nz
    return est


def care_condition(A, B, Q, R, P, iterations=8, seed=0):
    """An estimate of the relative condition number of the stabilizing CARE solution P.

    Byers' condition number as Kenney and Hewer write it: with G = B R^{-1} B^T, the closed
    loop Ac = A - G P and Omega(Z) = Ac^T Z + Z Ac,

        kappa = (||Omega^{-1}|| ||Q|| + ||Theta|| ||A|| + ||Pi|| ||G||) / ||P||,

    Theta(Z) = Omega^{-1}(Z^T P + P Z), Pi(Z) = Omega^{-1}(P Z P), the operator norms induced
    by the Frobenius norm, each estimated by ``iterations`` steps of the power method on the
    operator's adjoint times itself (Lyapunov solves on one Schur form of Ac). A relative
    perturbation eps of A, G and Q moves P by up to about kappa eps (first order).

    Returns inf when Ac is not Hurwitz (the condition number is then not defined).

    References
    ----------
    R. Byers, "Numerical condition of the algebraic Riccati equation", Contemp. Math. 47
    (1985). C. Kenney, G. Hewer, "The sensitivity of the algebraic and differential Riccati
    equations", SIAM J. Control Optim. 28 (1990).

    Examples
    --------
    A scalar CARE a p + p a - p^2 + q = 0 has p = a + sqrt(a^2 + q) and, with d = sqrt(a^2 + q),
    kappa = (q / (2 d) + 2 |a| p / (2 d) + p^2 / (2 d)) / p:

    >>> import numpy as np
    >>> a, q = 1.0, 3.0
    >>> p = a + np.sqrt(a * a + q); d = np.sqrt(a * a + q)
    >>> k = care_condition([[a]], [[1.0]], [[q]], [[1.0]], [[p]])
    >>> exact = (q / (2 * d) + 2 * abs(a) * p / (2 * d) + p * p / (2 * d)) / p
    >>> bool(abs(k - exact) <= 1e-12 * exact)
    True
    """
    A, B, Q, R, P = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, Q, R, P))
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    Ac = A - G @ P
    if n == 0 or not spectral_abscissa(Ac) < 0:
        return np.inf
    lyap = _Lyapunov(Ac)
    rng = np.random.default_rng(seed)
    omega = _operator_norm(lyap.inv, lyap.inv_adjoint, n, rng, iterations)
    theta = _operator_norm(lambda Z: lyap.inv(Z.T @ P + P @ Z),
                           lambda W: 2 * P @ lyap.inv_adjoint(W), n, rng, iterations)
    pi = _operator_norm(lambda Z: lyap.inv(P @ Z @ P),
                        lambda W: P @ lyap.inv_adjoint(W) @ P, n, rng, iterations)
    nP = max(np.linalg.norm(P, "fro"), np.finfo(float).tiny)
    return float((omega * np.linalg.norm(Q, "fro") + theta * np.linalg.norm(A, "fro")
                  + pi * np.linalg.norm(G, "fro")) / nP)


def compare_with_scipy_care(A, B, Q, R, P):
    """Call ``scipy.linalg.solve_continuous_are`` directly on (A, B, Q, R) and compare.

    The direct call ignores that (A, Q) is not detectable. Returns a dict with
    ``status`` ("solved" or the error text), ``difference`` ||P_scipy - P||_F /
    ||P||_F, ``relative_residual`` of scipy's P, and the eigenvalue of smallest
    modulus each leaves in the closed loop.
    """
    A, B, Q, R = validate_are(A, B, Q, R)
    out = {"status": "solved", "difference": None, "relative_residual": None,
           "closest_to_zero_scipy": None, "closest_to_zero_minimal": None}

    def smallest(Pm):
        w = np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ Pm))
        z = w[np.argmin(np.abs(w))]
        return [float(z.real), float(z.imag)]

    out["closest_to_zero_minimal"] = smallest(P)
    try:
        Ps = sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        out["status"] = f"failed: {exc}"
        return out
    if not np.all(np.isfinite(Ps)):
        out["status"] = "failed: non-finite solution"
        return out
    out["difference"] = float(np.linalg.norm(Ps - P) / max(np.linalg.norm(P), 1e-300))
    out["relative_residual"] = _rel(care_residual(A, B, Q, R, Ps), Ps, Q)
    out["closest_to_zero_scipy"] = smallest(Ps)
    return out
