"""The routes to a stabilizing CARE solution and its residuals (eq. 7).

Newton-Kleinman refinement, the extended-precision defect correction, the dual multi-float
Newton iteration and the residual in multi-float.
"""

import numpy as np
import scipy.linalg as sla

from ..errors import InvalidMatrixError, reraise_input_error
from ..multifloat import (mf_add, mf_matmul, mf_neg, mf_solve_refined, mf_to_float, mf_transpose,
                          multifloat, unit_roundoff)
from ..settings import DEFAULTS

__all__ = ["ACCURATE_RTOL", "DUAL_FIRST_RTOL", "validate_are", "care_residual",
           "relative_residual_norm", "newton_kleinman", "EXTENDED", "HAVE_EXTENDED",
           "extended_defect_correction", "dual_care", "care_residual_mf", "PRECISION_NAME",
           "CONVERGED_TOL_ULPS", "CONVERGED_ULPS", "dual_multifloat_riccati"]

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


def relative_residual_norm(res, P, Q):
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
    hist = [relative_residual_norm(res, P, Q)]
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
            rn = relative_residual_norm(resn, Pn, Q)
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

    Parameters
    ----------
    A, B, Q, R : ndarray
        Eq. (7)'s matrices.
    Uo : ndarray
        Orthonormal basis of the observable part, n x n_o.
    Po : ndarray
        The start on the observable part, n_o x n_o.
    maxiter : int
        Most Newton steps.

    Returns
    -------
    P : ndarray
        The best stored P, in double precision.
    relative_residual : float
        Its residual, relative to its norm.
    history : list of float
        The relative residual after each step.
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
        rel = relative_residual_norm(Res.astype(float), P, Q)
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


def dual_care(A, G, Q):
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


PRECISION_NAME = {2: "double-double", 3: "triple-double"}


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
    maxiter : int
        Most dual Newton steps.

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
    name = PRECISION_NAME[terms]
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
            Xf = dual_care(mf_to_float(Ao), mf_to_float(Go), mf_to_float(Qo))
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
