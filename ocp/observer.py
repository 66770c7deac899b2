"""Distributed observer and distributed control (Section 4, eq. 8-16, 26, 40; Theorems 2-3).

Conventions. The control weight r enters through the gain K = R^{-1} Bbar^T P
(r = 1 is the paper), so every "Bbar_k Bbar_k^T P" of the paper reads
Bbar_k K_k with K_k the k-th row of K. Typos fixed per docs/paper-errata.md: eq. (13) uses
sum_k Bbar_k K_k (e_k - e_j); (14) uses L_1 (x) I_{n+m}; (15)-(17) use
T~ K; W = I_{n+m}.

With per-leader Lyapunov matrices T_j (``T_list``) leader j couples with
chi T_j^{-1} in eq. (10); the paper's design is T_j = T for all j.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .errors import InputError, NotObservableError, NumericalFailure
from .linalg import (abscissa_with_level, eigenvalue_level, spectral_abscissa,
                     unobservable_subspace)
from .simulation import MODAL_COND_LIMIT
from .settings import DEFAULTS

__all__ = ["ObserverDesign", "design_observer", "measurement_matrices", "error_matrix",
           "coupling_matrix", "full_closed_loop", "distributed_loop_matrix",
           "paper_chi_bound", "stability_threshold", "distributed_limit", "ObserverDesignError",
           "simulate_distributed", "local_rules_similarity_residual", "weighted_error_pencil",
           "consensus_basis", "leader_error_dynamics", "coupling_direction", "choose_chi",
           "amplitude_range", "max_inverse_eigenvalue", "DistributedRun", "distributed_run", "certified_rerun"]


class ObserverDesignError(NumericalFailure):
    """A numerical step of the observer recipe of Sections 4-5 failed (named in the message)."""


def measurement_matrices(problem):
    """C_j (eq. 8), 2 x (n+m): leader i_j sees x_{i_j} and z_j. Returns (list C_j, stacked C)."""
    n, m = problem.n, problem.m
    Cs = []
    for j, i in enumerate(problem.leaders):
        C = np.zeros((2, n + m))
        C[0, i] = 1.0
        C[1, n + j] = 1.0
        Cs.append(C)
    return Cs, np.vstack(Cs)


@dataclass
class ObserverDesign:
    """Every named quantity of the Section 4 / Section 5 observer design.

    Attributes
    ----------
    C_list, C : measurement matrices (eq. 8).
    P_hat : filter ARE solution m Abar P + m P Abar^T - P C^T C P + I = 0 (Section 5).
    F, F_list : F = P_hat C^T, F_j = P_hat C_j^T (eq. 46).
    T : Lyapunov solution of (m Abar - F C)^T T + T (m Abar - F C) = -I (eq. 11).
    N_list : N_j = Abar - Bbar K - F_j C_j (eq. 41).
    Lambda_list : Lambda_j = (Abar - F_j C_j)^T T + T (Abar - F_j C_j).
    K_coupling : K = I_m (x) (-Bbar K) + 1_m (x) [Bbar_1 K_1, ..., Bbar_m K_m] (under eq. 16).
    K_hat : [Bbar_1 K_1, ..., Bbar_m K_m] (eq. 40).
    T_bar, T_tilde, Lambda_block, Lambda_tilde, Phi : as under (16) and in (15).
    L1, lambda2 : leader-graph Laplacian and its lambda_2.
    checks : dict of residuals of every solve and identity, each relative.
    """

    C_list: list
    C: np.ndarray
    P_hat: np.ndarray
    F: np.ndarray
    F_list: list
    T: np.ndarray
    N_list: list
    Lambda_list: list
    K_coupling: np.ndarray
    K_hat: np.ndarray
    T_bar: np.ndarray
    T_tilde: np.ndarray
    Lambda_block: np.ndarray
    Lambda_tilde: np.ndarray
    Phi: np.ndarray
    L1: np.ndarray
    lambda2: float
    gain: np.ndarray
    observable: bool
    checks: dict = field(default_factory=dict)


def coupling_matrix(problem, gain):
    """(K_coupling, K_hat) of eq. (16) and (40) for the feedback gain K = R^{-1} Bbar^T P."""
    m = problem.m
    Bb = problem.Bbar
    blocks = [Bb[:, [k]] @ gain[[k], :] for k in range(m)]   # Bbar_k K_k
    K_hat = np.hstack(blocks)
    BK = Bb @ gain
    Kc = np.kron(np.ones((m, 1)), K_hat) - np.kron(np.eye(m), BK)
    return Kc, K_hat


def design_observer(problem, P):
    """The observer of Section 5: F from the filter ARE, T from (11), Lambda_j, K, Phi.

    Raises
    ------
    NotObservableError
        (Abar, C) is not observable from the leaders' measurements (an input property).
    ObserverDesignError
        The filter ARE fails, m Abar - F C is not Hurwitz, or T is not positive definite.
    """
    m, N = problem.m, problem.N
    Ab = problem.Abar
    gain = np.linalg.solve(problem.R, problem.Bbar.T @ P)
    Cs, C = measurement_matrices(problem)
    unobs = unobservable_subspace(Ab, C)
    observable = unobs.shape[1] == 0
    if not observable:
        raise NotObservableError(
            f"(Abar, C) is not observable (unobservable dimension {unobs.shape[1]}): "
            "the leaders' own measurements cannot reconstruct the state")
    checks = {}
    # filter ARE in CARE form: (m Abar)^T^T ... = solve_continuous_are(a=(m Abar)^T, b=C^T)
    try:
        Ph = sla.solve_continuous_are((m * Ab).T, C.T, np.eye(N), np.eye(C.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ObserverDesignError(f"filter ARE failed: {exc}") from None
    Ph = (Ph + Ph.T) / 2
    from .riccati import newton_kleinman
    Ph, _ = newton_kleinman((m * Ab).T, C.T, np.eye(N), np.eye(C.shape[0]), Ph)
    res = m * Ab @ Ph + m * Ph @ Ab.T - Ph @ C.T @ C @ Ph + np.eye(N)
    checks["filter_are_relative_residual"] = float(np.linalg.norm(res) / np.linalg.norm(Ph))
    checks["filter_are_min_eig"] = float(np.linalg.eigvalsh(Ph).min())
    F = Ph @ C.T
    Fs = [Ph @ Cj.T for Cj in Cs]
    Ao = m * Ab - F @ C
    checks["m_Abar_minus_FC_abscissa"] = spectral_abscissa(Ao)
    if checks["m_Abar_minus_FC_abscissa"] >= 0:
        raise ObserverDesignError("m Abar - F C is not Hurwitz")
    T = sla.solve_continuous_lyapunov(Ao.T, -np.eye(N))
    T = (T + T.T) / 2
    checks["lyapunov_T_relative_residual"] = float(
        np.linalg.norm(Ao.T @ T + T @ Ao + np.eye(N)) / np.linalg.norm(T))
    checks["T_min_eig"] = float(np.linalg.eigvalsh(T).min())
    if checks["T_min_eig"] <= 0:
        raise ObserverDesignError("T from eq. (11) is not positive definite")
    BK = problem.Bbar @ gain
    Ns = [Ab - BK - Fj @ Cj for Fj, Cj in zip(Fs, Cs)]
    Lams = [(Ab - Fj @ Cj).T @ T + T @ (Ab - Fj @ Cj) for Fj, Cj in zip(Fs, Cs)]
    checks["sum_Lambda_plus_I"] = float(np.linalg.norm(sum(Lams) + np.eye(N)) / np.linalg.norm(T))
    Kc, K_hat = coupling_matrix(problem, gain)
    omega = np.random.default_rng(0).normal(size=N)
    # K = 0 when m = 1 (nothing to couple): the identity then holds trivially
    checks["K_consensus_annihilation"] = float(
        np.linalg.norm(Kc @ np.kron(np.ones(m), omega))
        / max(np.linalg.norm(Kc) * np.linalg.norm(omega), np.finfo(float).tiny))
    Tbar = np.kron(np.eye(m), T)
    Ttil = np.kron(np.ones((1, m)), T)
    Lam = sla.block_diag(*Lams)
    Lamt = np.hstack(Lams)
    Phi = Tbar @ Kc + Kc.T @ Tbar + Lam
    return ObserverDesign(Cs, C, Ph, F, Fs, T, Ns, Lams, Kc, K_hat, Tbar, Ttil, Lam, Lamt,
                          (Phi + Phi.T) / 2, problem.L1, problem.lambda2, gain, observable, checks)


def paper_chi_bound(design):
    """The paper's bound (16), corrected per docs/paper-errata.md, item 4:

    chi > lambda_max( Phi + (Lambda~ + T~ K)^T W^{-1} (Lambda~ + T~ K) ) / (2 lambda_2(L_1)),
    W = I. Returns the right-hand side.

    Raises
    ------
    InputError
        A single leader (lambda_2(L_1) = 0): the bound is undefined.
    """
    if design.lambda2 <= 0:
        raise InputError(
            "bound (16) needs lambda_2(L_1) > 0; with a single leader L_1 = 0 and chi multiplies "
            "nothing (W does not depend on chi)")
    X = design.Lambda_tilde + design.T_tilde @ design.K_coupling
    S = design.Phi + X.T @ X
    return float(np.linalg.eigvalsh((S + S.T) / 2).max() / (2 * design.lambda2))


def error_matrix(problem, design, chi, T_list=None):
    """W^(chi) of eq. (26): blkdiag(Abar - F_j C_j) + K - chi blkdiag(T_j^{-1}) (L_1 (x) I)."""
    Cpl = coupling_direction(problem, design, T_list)
    return _observer_drift(problem, design) + design.K_coupling - chi * Cpl


def coupling_direction(problem, design, T_list=None):
    """M = blkdiag(T_j^{-1}) (L_1 (x) I), so that W^(chi) = W^(0) - chi M (eq. 26)."""
    m, N = problem.m, problem.N
    Ts = [design.T] * m if T_list is None else list(T_list)
    return sla.block_diag(*[np.linalg.inv(Tj) for Tj in Ts]) @ np.kron(design.L1, np.eye(N))


def leader_error_dynamics(problem, design):
    """[Abar - F_1 C_1, ..., Abar - F_m C_m], each leader's uncoupled error dynamics (eq. 26)."""
    return [problem.Abar - Fj @ Cj for Fj, Cj in zip(design.F_list, design.C_list)]


def _observer_drift(problem, design):
    """blkdiag(Abar - F_j C_j), the uncoupled part of eq. (26)."""
    return sla.block_diag(*leader_error_dynamics(problem, design))


def consensus_basis(L1, N):
    """Orthonormal U = [U_c, U_r] with U_c = (1/sqrt m) 1_m (x) I_N and U_r spanning its complement.

    U_r^T (L1 (x) I) U_r = diag(mu_2..mu_m) (x) I_N with mu the Laplacian's non-zero eigenvalues.
    Returns (U_c, U_r, mu) — mu sorted, of length m - 1.
    """
    w, V = np.linalg.eigh(L1)
    m = L1.shape[0]
    # the eigenvector of 0 is +-1/sqrt(m); force it exactly
    Vr = V[:, 1:]
    Vr = Vr - np.outer(np.ones(m) / m, np.ones(m) @ Vr)
    Vr, _ = np.linalg.qr(Vr)
    mu = np.diag(Vr.T @ L1 @ Vr)
    Uc = np.kron(np.ones((m, 1)) / np.sqrt(m), np.eye(N))
    Ur = np.kron(Vr, np.eye(N))
    return Uc, Ur, mu


def weighted_error_pencil(problem, design, chi, T_list=None):
    """(G, T_bar) with T_bar W^(chi) = G = T_bar (blkdiag(Abar - F_j C_j) + K) - chi (L_1 (x) I).

    The same error dynamics (26) written as T_bar e' = G e. Here the coupling
    enters as the exact Laplacian chi (L_1 (x) I), so its kernel 1_m (x) R^{n+m}
    survives rounding and no T^{-1} multiplies chi. On checkerboard_7x7
    (cond T = 1.3e7) this turns the componentwise condition number of Theorem 3's
    limit from 1.6e13 (computed from W^) into 2.6e9 (from G), measured.
    T_bar = blkdiag(T_j).
    """
    Tb, DK = _pencil_factors(problem, design, T_list)
    return Tb @ DK - chi * np.kron(design.L1, np.eye(problem.N)), Tb


def _pencil_factors(problem, design, T_list=None):
    """(T_bar, blkdiag(Abar - F_j C_j) + K): G = T_bar (D + K) - chi (L_1 (x) I)."""
    Ts = [design.T] * problem.m if T_list is None else list(T_list)
    return sla.block_diag(*Ts), _observer_drift(problem, design) + design.K_coupling


def full_closed_loop(problem, design, chi, T_list=None):
    """M^ = [[A~, -K^], [0, W^]] of eq. (40) in (xbar, e) coordinates."""
    At = problem.Abar - problem.Bbar @ design.gain
    W = error_matrix(problem, design, chi, T_list)
    N, mN = problem.N, W.shape[0]
    M = np.zeros((N + mN, N + mN))
    M[:N, :N] = At
    M[:N, N:] = -design.K_hat
    M[N:, N:] = W
    return M


def distributed_loop_matrix(problem, design, chi, T_list=None):
    """The plant and the m observers (10) in (xbar, xhat_1, ..., xhat_m) coordinates.

    Built from the local rules only: leader j applies v_j = -K_j xhat_j (eq. 9),
    its observer uses N_j, F_j o_j = F_j C_j xbar and chi T_j^{-1} times the
    differences to its leader-graph neighbours. Independent of eq. (26)/(40).
    """
    m, N = problem.m, problem.N
    Tinv = [np.linalg.inv(design.T)] * m if T_list is None else [np.linalg.inv(T) for T in T_list]
    S = np.zeros((N * (m + 1), N * (m + 1)))
    S[:N, :N] = problem.Abar
    for k in range(m):
        S[:N, N * (k + 1):N * (k + 2)] -= problem.Bbar[:, [k]] @ design.gain[[k], :]
    A1 = design.L1
    for j in range(m):
        rj = slice(N * (j + 1), N * (j + 2))
        S[rj, :N] = design.F_list[j] @ design.C_list[j]
        S[rj, rj] = design.N_list[j]
        for k in np.flatnonzero(A1[j] < 0):   # neighbours in G_l
            rk = slice(N * (k + 1), N * (k + 2))
            S[rj, rk] += chi * Tinv[j]
            S[rj, rj] -= chi * Tinv[j]
    return S


def stability_threshold(problem, design, T_list=None, chi_min=1e-3, chi_max=1e12,
                        per_decade=1, decades_after=3, tol=1e-6):
    """Smallest chi with W^(chi) Hurwitz: an upward log-scan, then bisection.

    The scan climbs from ``chi_min`` in ``per_decade`` steps per decade until
    W^(chi) is Hurwitz, then goes on for ``decades_after`` decades (or to
    ``chi_max``) to detect non-monotone stability; each stable interval's lower
    end is bisected to relative accuracy ``tol``. The threshold is the lower
    end of the last interval (stable up to the end of the scan). The spectral
    abscissa is only trusted where it exceeds its rounding level
    ``1e-13 * ||W||``; the scan stops at the first chi where it does not, except
    at chi = 0, where a marginal W(0) counts as not stable (``marginal_at_zero``)
    and the threshold is bisected in (0, first stable chi] to an absolute floor
    ``tol * chi_min``.

    Returns
    -------
    dict with ``threshold`` (None if never stable), ``intervals``,
    ``monotone`` (one stable interval on the scanned range), ``scanned_to``,
    ``evaluations``.
    """
    sa = _AbscissaOracle(problem, design, T_list)
    grid = [0.0] + list(np.logspace(np.log10(chi_min), np.log10(chi_max),
                                    int(round(np.log10(chi_max / chi_min) * per_decade)) + 1))
    status, scanned, first_stable, marginal0 = _log_scan(sa, grid, chi_min, decades_after)
    if first_stable is None:
        return {"threshold": None, "intervals": [], "monotone": None,
                "scanned_to": scanned[-1] if scanned else None, "evaluations": sa.evaluations,
                "reason": (f"W^(chi) not Hurwitz for any chi scanned up to {scanned[-1]:.3g}"
                           if scanned else "the spectral abscissa of W^(chi) is at its rounding "
                           "level at every chi tried: stability cannot be decided")}
    intervals = _stable_runs(status)
    refined = []
    for i0, i1 in intervals:
        lo = (_bisect_crossing(sa, scanned[i0 - 1], scanned[i0], tol, chi_min) if i0 > 0
              else scanned[i0])
        refined.append([float(lo), float(scanned[i1])])
    last_ok = intervals[-1][1] == len(status) - 1
    thr = refined[-1][0] if last_ok else None
    out = {"threshold": thr, "intervals": refined, "monotone": len(refined) == 1 and last_ok,
           "scanned_to": float(scanned[-1]), "evaluations": sa.evaluations,
           "marginal_at_zero": marginal0}
    if thr is None:
        out["reason"] = "W^(chi) loses stability again before the end of the scan"
    else:
        a_thr, level = sa(thr)
        out["abscissa_at_threshold"] = a_thr
        # near the crossing the abscissa's sign is below its rounding level: the chi band
        # where it is, from the abscissa's slope up to 1.01 x (relative to the threshold)
        out["abscissa_rounding_level_at_threshold"] = level
        out["rounding_band_relative"] = None
        if thr > 0:   # (a threshold of 0 is W(0) Hurwitz: no crossing to resolve)
            slope = (sa.abscissa(1.01 * thr) - a_thr) / (0.01 * thr)
            if slope < 0:
                out["rounding_band_relative"] = float(level / -slope / thr)
    return out


class _AbscissaOracle:
    """chi -> (spectral abscissa of W^(chi), its rounding level); counts its evaluations.

    W^(chi) = W^(0) - chi M with W^(0) and M formed once; each chi's eigenvalues are
    computed once (the bisection revisits the scan's ends), and the rounding level, which
    costs a norm and an inverse iteration, only when asked for (:meth:`abscissa` does not).
    """

    def __init__(self, problem, design, T_list):
        self.W0 = _observer_drift(problem, design) + design.K_coupling
        self.M = coupling_direction(problem, design, T_list)
        self.evaluations = 0
        self._seen = {}

    def _eig(self, c):
        if c not in self._seen:
            self.evaluations += 1
            w = np.linalg.eigvals(self.W0 - c * self.M)
            self._seen[c] = [w[int(np.argmax(w.real))], None]   # rightmost eigenvalue, level
        return self._seen[c]

    def abscissa(self, c):
        return float(self._eig(c)[0].real)

    def __call__(self, c):
        seen = self._eig(c)
        lam = seen[0]
        a_ = float(lam.real)
        if seen[1] is None:
            W = self.W0 - c * self.M
            noise = 1e-13 * np.linalg.norm(W, 1)
            if abs(a_) <= noise:   # ambiguous at the norm-wise level: the eigenvalue's condition
                noise = eigenvalue_level(W, lam)
            seen[1] = noise
        return a_, seen[1]


def _log_scan(sa, grid, chi_min, decades_after):
    """Stability at each chi of ``grid`` until ``decades_after`` decades past the first stable
    one, or until the abscissa reaches its rounding level (nothing can be decided beyond)."""
    status, first_stable, scanned = [], None, []
    marginal0 = False
    for c in grid:
        a_, noise = sa(c)
        if abs(a_) <= noise:
            if c == 0.0:
                # W(0) marginal (a zero mode only the coupling moves): count it as not stable
                # and go on, so the threshold is bisected in (0, first stable chi]
                marginal0 = True
                a_ = 0.0
            else:
                break
        status.append(a_ < 0)
        scanned.append(c)
        if a_ < 0 and first_stable is None:
            first_stable = len(status) - 1
        if first_stable is not None and c >= max(scanned[first_stable], chi_min) * 10 ** decades_after:
            break
    return status, scanned, first_stable, marginal0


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
    signs read inside it are rounding noise (on checkerboard_7x7 +-2 % of the threshold,
    where a tolerance of 1e-6 cost a dozen more eigenvalue problems of order 1752), so the
    bisection stops there.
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


def local_rules_similarity_residual(problem, design, chi, T_list=None):
    """|| V^{-1} S V - M^ || / ||M^|| for V: (xbar, e) -> (xbar, xhat_j = xbar + e_j).

    S is :func:`distributed_loop_matrix` (built from the local rules (9)-(10)),
    M^ is :func:`full_closed_loop` (eq. 26, 40): a small value confirms that
    the error dynamics (13) follow from the observer as implemented.
    """
    m, N = problem.m, problem.N
    S = distributed_loop_matrix(problem, design, chi, T_list)
    M = full_closed_loop(problem, design, chi, T_list)
    V = np.eye(N * (m + 1))
    V[N:, :N] = np.kron(np.ones((m, 1)), np.eye(N))
    Vinv = V.copy()
    Vinv[N:, :N] *= -1
    return float(np.linalg.norm(Vinv @ S @ V - M) / np.linalg.norm(M))


def _phi(a, w, t):
    """int_0^t exp(a (t - s)) exp(w s) ds, stable when w ~ a (elementwise, complex)."""
    a, w = np.broadcast_arrays(np.asarray(a, dtype=complex), np.asarray(w, dtype=complex))
    d = w - a
    dt = d * t
    out = np.empty(a.shape, dtype=complex)
    small = np.abs(dt) < 1e-8
    out[small] = np.exp(a[small] * t) * t * (1.0 + dt[small] / 2)
    # factor out the exponential with the larger real part, so nothing overflows
    up = ~small & (d.real <= 0)
    out[up] = np.exp(a[up] * t) * np.expm1(dt[up]) / d[up]
    dn = ~small & (d.real > 0)
    out[dn] = -np.exp(w[dn] * t) * np.expm1(-dt[dn]) / d[dn]
    return out


def simulate_distributed(problem, design, chi, xbar0, xhat0, t_final, n_points=401, T_list=None):
    """Simulation of plant + observers in (xbar, e) coordinates (eq. 40), mode by mode.

    The cascade xbar' = A~ xbar - K^ e, T_bar e' = G e (:func:`weighted_error_pencil`,
    the same W^ = T_bar^{-1} G) is solved with the eigen-decomposition of A~,
    the generalised eigen-decomposition (QZ) of the pencil (G, T_bar) in consensus
    coordinates (:func:`consensus_basis`), and the exact
    modal convolution int exp(A~ (t-s)) K^ exp(W^ s) ds. This avoids the
    rounding drift that the local-rule matrix S (entries ~ chi) causes in a
    matrix exponential, the eigenvector ill-conditioning of the full M^, and
    the eigenvalue errors eps ||W^|| of W^ itself (||W^|| reaches 1e11 on the
    7 x 7 loops, which moves their slowest error mode, -0.02, by 1e-4 relative).
    Each eigenvector condition number is checked against ``MODAL_COND_LIMIT``;
    :func:`local_rules_similarity_residual` ties M^ to the local rules.

    Returns (t, xbar (k, N), e (k, m, N), status).
    """
    m, N = problem.m, problem.N
    At = problem.Abar - problem.Bbar @ design.gain
    Tb, DK = _pencil_factors(problem, design, T_list)
    H = Tb @ DK
    G = H - chi * np.kron(design.L1, np.eye(N))         # = weighted_error_pencil(...)[0]
    e0 = (np.asarray(xhat0) - np.asarray(xbar0)[None, :]).ravel()
    la, Va = np.linalg.eig(At)
    # QZ in consensus coordinates [U_c, U_r], the disagreement part scaled down when the
    # coupling chi (L_1 (x) I) dominates: on checkerboard_7x7 this moves the modal limit from
    # 1.3e-6 to 6e-8 of the LU-based prediction (QZ in the original coordinates loses more)
    Uc, Ur, _ = consensus_basis(design.L1, N)
    U = np.hstack([Uc, Ur])
    h = np.linalg.norm(H, 2)
    sr = np.sqrt(h / max(h, chi * np.linalg.norm(design.L1, 2)))
    sc_ = np.concatenate([np.ones(N), np.full(Ur.shape[1], sr)])
    lw, Vs = sla.eig(sc_[:, None] * (U.T @ G @ U) * sc_[None, :],
                     sc_[:, None] * (U.T @ Tb @ U) * sc_[None, :])
    Vw = U @ (sc_[:, None] * Vs)
    ca, cw = np.linalg.cond(Va), np.linalg.cond(Vw)
    if max(ca, cw) > MODAL_COND_LIMIT or not np.all(np.isfinite(lw)):
        from .simulation import simulate_linear
        M = full_closed_loop(problem, design, chi, T_list)
        tr = simulate_linear(M, np.concatenate([xbar0, e0]), t_final, n_points=n_points,
                             method="expm")
        return (tr.t, tr.x[:, :N], tr.x[:, N:].reshape(len(tr.t), m, N),
                f"eigenvectors ill-conditioned (cond {max(ca, cw):.1e}); used expm, unverified")
    t = np.linspace(0.0, t_final, n_points)
    a0 = np.linalg.solve(Va, xbar0)
    c0 = np.linalg.solve(Vw, e0)
    H = np.linalg.solve(Va, design.K_hat @ Vw)       # modal coupling
    E = np.exp(np.outer(t, lw)) * c0[None, :]        # modal e(t)
    e = (E @ Vw.T).real
    X = np.empty((n_points, N), dtype=complex)
    for k, tk in enumerate(t):
        conv = (H * _phi(la[:, None], lw[None, :], tk)) @ c0
        X[k] = np.exp(la * tk) * a0 - conv
    xbar = (X @ Va.T).real
    return t, xbar, e.reshape(n_points, m, N), f"ok (cond V_A = {ca:.1e}, cond V_W = {cw:.1e})"


def distributed_limit(problem, design, psi1_hat, chi, xbar0, xhat0, p0=None, T_list=None):
    """Theorem 3: the limit amplitude psi_hat^T (xbar0 + K^ W^{-1} e0) and the U_2 test.

    W^{-1} e0 is computed as G^{-1} T_bar e0 (:func:`weighted_error_pencil`). Also
    returns the affine map p = c + g^T xhat0 (for fixed xbar0), so the range of p
    over a box of observer initial states can be stated exactly, and
    ``relative_accuracy``: eps times the componentwise condition number of the
    coefficient with respect to the rounding of G's factors T_bar and
    blkdiag(Abar - F_j C_j) + K (first-order, |y|^T |T_bar| |D + K| |x| / |p|), the
    best agreement any double-precision simulation can be expected to reach.
    """
    m, N = problem.m, problem.N
    e0 = (np.asarray(xhat0) - np.asarray(xbar0)[None, :]).ravel()
    Tb, DK = _pencil_factors(problem, design, T_list)
    Lk = np.kron(design.L1, np.eye(N))
    G = Tb @ DK - chi * Lk                              # = weighted_error_pencil(...)[0]
    b = design.K_hat.T @ psi1_hat
    lu = sla.lu_factor(G)
    z = sla.lu_solve(lu, b, trans=1)
    z = z + sla.lu_solve(lu, b - G.T @ z, trans=1)      # one step of iterative refinement
    y2 = Tb @ z                                         # (psi_hat^T K^ W^{-1})^T
    coeff = float(psi1_hat @ xbar0 + y2 @ e0)
    c0 = float(psi1_hat @ xbar0 - y2 @ np.kron(np.ones(m), xbar0))
    x = sla.lu_solve(lu, Tb @ e0)
    kappa = float(np.abs(z) @ (np.abs(Tb) @ np.abs(DK) + np.abs(chi) * np.abs(Lk)) @ np.abs(x)
                  + np.abs(y2) @ np.abs(e0))
    rel_acc = float(np.finfo(float).eps * kappa / max(abs(coeff), np.finfo(float).tiny))
    in_u2 = None
    if p0 is not None:
        in_u2 = bool(abs(coeff) > p0 * np.sqrt(problem.n) / np.linalg.norm(problem.x_star))
    return {"coefficient": coeff, "in_U2": in_u2, "offset": c0, "gradient": y2,
            "relative_accuracy": rel_acc}


def max_inverse_eigenvalue(T_list):
    """max_j lambda_max(T_j^{-1}): chi times this is the effective coupling gain of (10)."""
    return max(np.linalg.eigvalsh(np.linalg.inv(T)).max() for T in T_list)


def choose_chi(spec, bound, threshold, single_leader):
    """The coupling gain the distributed loop runs with, and why.

    ``spec`` is ``"paper"`` (the bound (16), ``bound``), ``"threshold"`` (twice the
    exact threshold of W^(chi), ``threshold`` as from :func:`stability_threshold`) or a
    number. With a single leader L_1 = 0 and chi multiplies nothing: chi = 0.

    Returns
    -------
    (chi, how) ; chi is None when the threshold asked for was not found (``how`` then
    says why).
    """
    if single_leader and spec in ("paper", "threshold"):
        return 0.0, "a single leader: L_1 = 0, so chi multiplies nothing"
    if spec == "paper":
        return bound, "the bound (16) as evaluated here"
    if spec == "threshold":
        if threshold["threshold"] is None:
            return None, threshold["reason"]
        return 2.0 * threshold["threshold"], "twice the exact stability threshold"
    return float(spec), "given in the scenario"


def amplitude_range(limit, low, high):
    """Range of Theorem 3's limit amplitude over the box ``low <= xhat0 <= high``.

    ``limit`` is :func:`distributed_limit`'s dict: p = offset + gradient^T xhat0 is affine
    in the observer initial states, so its range over the box is exact.
    """
    g = limit["gradient"]
    centre = limit["offset"] + g.sum() * (low + high) / 2
    half = np.abs(g).sum() * (high - low) / 2
    return [centre - half, centre + half]


@dataclass(frozen=True)
class DistributedRun:
    """Theorem 3's predicted limit and the simulated distributed loop for one chi.

    ``limit`` is None (and the trajectory fields too) when W^(chi) is not Hurwitz.
    ``errors`` holds the estimation-error norms, shape (time, leader).
    """

    chi: float
    abscissa: float
    limit: dict = None
    t: np.ndarray = field(default=None, repr=False)
    xbar: np.ndarray = field(default=None, repr=False)
    errors: np.ndarray = field(default=None, repr=False)
    p_simulated: float = None
    t_final: float = None
    status: str = None
    relative_gap: float = None

    @property
    def hurwitz(self):
        return self.limit is not None


def distributed_run(problem, design, psi1_hat, slowest_rate, chi, xbar0, xhat0, p0=None,
                    T_list=None, t_final=None, n_points=401, cap=2000.0, abscissa=None):
    """Theorem 3's limit and the simulated distributed loop (9)-(10) for one chi (and T_j).

    The horizon is ``t_final``, else 40 / (slowest rate of the loop), capped at ``cap``.
    ``abscissa``: the spectral abscissa of W^(chi) if the caller has it (saves an
    eigendecomposition).
    """
    from .pattern import pattern_amplitude
    from .simulation import settle_time

    a = (float(np.max(np.linalg.eigvals(error_matrix(problem, design, chi, T_list)).real))
         if abscissa is None else float(abscissa))
    if not a < 0:
        return DistributedRun(chi, a)
    T = t_final or settle_time(min(-a, slowest_rate), cap=cap)
    lim = distributed_limit(problem, design, psi1_hat, chi, xbar0, xhat0, p0, T_list=T_list)
    t, xbar, err, status = simulate_distributed(problem, design, chi, xbar0, xhat0, T, n_points,
                                                T_list=T_list)
    p_sim = pattern_amplitude(xbar[-1, :problem.n], problem.alpha)
    p_pred = lim["coefficient"]   # x* = alpha, so the amplitude is the coefficient
    return DistributedRun(chi, a, lim, t, xbar, np.linalg.norm(err, axis=2), p_sim, T, status,
                          abs(p_sim - p_pred) / abs(p_pred) if p_pred else None)


#: Longest horizon of a re-run with a certified chi (modal: exact at any t).
RERUN_CAP = DEFAULTS.rerun_horizon_cap


def certified_rerun(problem, design, psi1_hat, slowest_rate, chi, xbar0, xhat0, p0=None,
                    T_list=None):
    """The distributed loop re-simulated with a certified chi: does it reach Theorem 3's limit?

    The simulation is modal (exact at any t), so a chi just above its threshold, with a
    slow error mode, is followed until it settles (40 / slowest rate, at most ``RERUN_CAP``)
    rather than cut at a plotting horizon. Converges means: errors down to 1e-8 of their
    start and the limit within 1e-6. ``converges`` is None (not simulated) when the spectral
    abscissa of W^(chi) is within the rounding level 50 n eps ||W||_1 of its eigenvalues: at
    chi ~ 1e14 (the 7 x 7 grids) double precision cannot tell its sign, let alone follow
    the loop; the chi is then certified by its LMI alone.
    """
    W = error_matrix(problem, design, chi, T_list)
    a, level = abscissa_with_level(W)
    if abs(a) <= level:
        return {"converges": None, "abscissa": a, "abscissa_rounding_level": level,
                "reason": (f"not simulated: the spectral abscissa of W(chi) ({a:.1e}) is within "
                           f"the rounding level {level:.1e} of its eigenvalues, so double "
                           "precision cannot follow the loop at this chi")}
    run = distributed_run(problem, design, psi1_hat, slowest_rate, chi, xbar0, xhat0, p0,
                          T_list, n_points=3, cap=RERUN_CAP, abscissa=a)
    if not run.hurwitz:
        return {"converges": False, "reason": f"W(chi) not Hurwitz (abscissa {run.abscissa:.3e})"}
    e, gap = run.errors, run.relative_gap
    return {"converges": bool(e[-1].max() <= 1e-8 * e[0].max() and gap is not None and gap <= 1e-6),
            "estimation_error_final": float(e[-1].max() / e[0].max()),
            "p_predicted": run.limit["coefficient"], "p_simulated": run.p_simulated,
            "relative_gap": gap, "t_final": run.t_final, "simulation_status": run.status}
