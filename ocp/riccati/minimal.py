"""The smallest PSD solution P^- of the ARE (Lemma 2): its orchestration and its record.

The observable part is solved by the routes of :mod:`~ocp.riccati.routes` from the starts of
:mod:`~ocp.riccati.starts`; the unobservable part is zero (Lemma 2).
"""

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ocp import clock

from ..errors import NotStabilizableError, NumericalFailure
from ..linalg import DEFAULT_RTOL, spectral_abscissa, unobservable_subspace
from ..rounding import PSD_RTOL
from .condition import care_condition
from .routes import (ACCURATE_RTOL, DUAL_FIRST_RTOL, HAVE_EXTENDED, PRECISION_NAME, care_residual,
                     care_residual_mf, dual_multifloat_riccati, extended_defect_correction,
                     newton_kleinman, relative_residual_norm, validate_are)
from .starts import stabilizing_care

__all__ = ["RiccatiResult", "minimal_psd_riccati", "STRICT_RTOL", "GREY_WEIGHT"]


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
    rel = relative_residual_norm(resid, P, Q)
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
        Po, how, fnotes = stabilizing_care(split.Ao, split.Bo, split.Qo, R, schur=False)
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
        rel = relative_residual_norm(resid, P, self.Q) if np.linalg.norm(P) > 0 else float(np.linalg.norm(resid))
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
            rel_m = relative_residual_norm(resid_m, Pm, Q)
            self.notes.append(f"{PRECISION_NAME[terms]} dual route: relative residual "
                              f"{rel_m:.1e} (formed in {PRECISION_NAME[terms]})")
            self.consider(Pm, rel_m, resid_m, f"dual-{PRECISION_NAME[terms]}", w_m)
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
    P0o, how, snotes = stabilizing_care(Ao, Bo, Qo, R, fallbacks=False, newton=False,
                                         hamiltonian=hamiltonian)
    pool.notes += snotes
    rel0 = 0.0
    if P0o is not None and Ao.size:
        rel0 = relative_residual_norm(care_residual(Ao, Bo, Qo, R, P0o), P0o, Qo)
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
    pool.consider(Pe, relative_residual_norm(resid_e, Pe, Q), resid_e, pool.method + "+extended-newton")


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
