"""The distributed loop (9)-(10): Theorem 3's limit, its simulation and the chi it runs with.

The plant and the m observers are simulated in (xbar, e) coordinates (eq. 40), mode by
mode, and the limit of Theorem 3 is computed from the weighted pencil (G, T_bar) of
:func:`ocp.observer.error_dynamics.weighted_error_pencil`; :class:`DistributedContext`
holds what every run of one scenario shares.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..errors import InputError, NumericalFailure
from ..linalg import abscissa_with_level, spectral_abscissa, symmetric_part
from ..pattern import pattern_amplitude
from ..settings import DEFAULTS
from ..simulation import MODAL_COND_LIMIT, settle_time, simulate_linear
from .error_dynamics import consensus_basis, error_matrix, full_closed_loop, pencil_factors
from .slow_fast import SlowFastSystem, coupling_sylvester
from .threshold import ThresholdStatus

__all__ = ["DistributedContext", "DistributedRun", "distributed_run", "certified_rerun",
           "simulate_distributed", "distributed_limit", "loop_horizon", "choose_chi",
           "amplitude_range"]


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


#: The slow-manifold form runs where the fast part it leaves out is, from the first sample
#: after t = 0 on, at most this fraction of the state's initial size (the order of a modal
#: trajectory's own rounding where ||W^|| is large, and far below what a plot resolves), and
#: below eps at the horizon, where the run's figures are read; else QZ runs.
FAST_PART_TOL = 1e-8


def simulate_distributed(problem, design, chi, xbar0, xhat0, t_final, n_points=401, T_list=None,
                         form="auto"):
    """Simulation of plant + observers in (xbar, e) coordinates (eq. 40), mode by mode.

    The cascade xbar' = A~ xbar - K^ e, e' = W^ e is solved with the eigen-decomposition of
    A~ and the exact modal convolution int exp(A~ (t-s)) K^ exp(W^ s) ds, in one of two
    forms (the status names it):

    - *slow manifold*: the split of W^(chi) (:mod:`ocp.observer.slow_fast`) block-triangularises
      it into the slow A_s (order N) and the fast A_f; the Sylvester equation
      F Y - Y A_f = -B_f moves the fast part's effect on (xbar, c) into their initial state,
      after which the loop is the order-2N cascade of A~ and A_s. The fast part
      exp(A_f t) r~(0) it then leaves out is bounded by exp(mu t) with mu the logarithmic
      2-norm of A_f; the form is used only where that bound is below
      :data:`FAST_PART_TOL` from the first sample on and below eps at ``t_final``. No
      eigen-decomposition of order mN is taken, and A_s's eigenvalues carry errors of
      eps ||A_s||, not eps ||W^||.
    - *QZ*: the generalised eigen-decomposition of the pencil (G, T_bar) of
      :func:`weighted_error_pencil` (the same W^ = T_bar^{-1} G) in consensus coordinates
      (:func:`consensus_basis`). This avoids the rounding drift that the local-rule matrix S
      (entries ~ chi) causes in a matrix exponential, the eigenvector ill-conditioning of the
      full M^, and the eigenvalue errors eps ||W^|| of W^ itself (||W^|| reaches 1e11 on
      the 7 x 7 loops, which moves their slowest error mode, -0.02, by 1e-4 relative).

    ``form`` is "auto" (the slow manifold where it applies, else QZ) or "qz". Each
    eigenvector condition number is checked against ``MODAL_COND_LIMIT`` (beyond it a
    matrix exponential runs, reported unverified);
    :func:`local_rules_similarity_residual` ties M^ to the local rules.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
    chi : float
        The coupling gain.
    xbar0 : array_like
        xbar(0), of length N = n + m.
    xhat0 : array_like
        The m observers' initial states, m x N.
    t_final : float
        The horizon.
    n_points : int
        Samples on [0, t_final].
    T_list : list of ndarray, optional
        The leaders' T_j (default: the paper's T for every leader).
    form : {"auto", "qz"}
        The modal form (above).

    Returns
    -------
    t : ndarray
        The sample times, k of them.
    xbar : ndarray
        The state, k x N.
    e : ndarray
        The estimation errors, k x m x N.
    status : str
        The form used, and whether its checks passed.

    Raises
    ------
    InputError
        ``form`` is neither "auto" nor "qz".
    """
    if form not in ("auto", "qz"):
        raise InputError(f"simulate_distributed: form must be 'auto' or 'qz', not {form!r}")
    m, N = problem.m, problem.N
    At = problem.Abar - problem.Bbar @ design.gain
    e0 = (np.asarray(xhat0) - np.asarray(xbar0)[None, :]).ravel()
    t = np.linspace(0.0, t_final, n_points)
    la, Va = np.linalg.eig(At)
    slow = (None if form == "qz" else
            _slow_manifold_form(problem, design, chi, At, xbar0, e0, t, T_list))
    if slow is None:
        lw, Vw = _pencil_modes(problem, design, chi, T_list)
        x0, z0, K, E, used = xbar0, e0, design.K_hat, None, "QZ"
    else:
        x0, z0, K, E, lw, Vw, used = slow
    ca, cw = np.linalg.cond(Va), np.linalg.cond(Vw)
    if max(ca, cw) > MODAL_COND_LIMIT or not np.all(np.isfinite(lw)):
        M = full_closed_loop(problem, design, chi, T_list)
        tr = simulate_linear(M, np.concatenate([xbar0, e0]), t_final, n_points=n_points,
                             method="expm")
        return (tr.t, tr.x[:, :N], tr.x[:, N:].reshape(len(tr.t), m, N),
                f"eigenvectors ill-conditioned (cond {max(ca, cw):.1e}); used expm, unverified")
    xbar, z = _modal_cascade(la, Va, K, lw, Vw, x0, z0, t)
    e = z
    if E is not None:
        e = z @ E.T
        xbar[0], e[0] = xbar0, e0      # the fast part is not left out at t = 0
    return (t, xbar, e.reshape(n_points, m, N),
            f"ok, {used} (cond V_A = {ca:.1e}, cond V_W = {cw:.1e})")


def _pencil_modes(problem, design, chi, T_list):
    """(eigenvalues, eigenvectors) of W^(chi) by QZ on the pencil (G, T_bar) in consensus
    coordinates [U_c, U_r], the disagreement part scaled down when the coupling
    chi (L_1 (x) I) dominates: QZ in the original coordinates loses more digits of the modal
    limit where chi is large."""
    N = problem.N
    Tb, DK = pencil_factors(problem, design, T_list)
    H = Tb @ DK
    G = H - chi * np.kron(design.L1, np.eye(N))         # = weighted_error_pencil(...)[0]
    Uc, Ur, _ = consensus_basis(design.L1, N)
    U = np.hstack([Uc, Ur])
    h = np.linalg.norm(H, 2)
    sr = np.sqrt(h / max(h, chi * np.linalg.norm(design.L1, 2)))
    sc_ = np.concatenate([np.ones(N), np.full(Ur.shape[1], sr)])
    lw, Vs = sla.eig(sc_[:, None] * (U.T @ G @ U) * sc_[None, :],
                     sc_[:, None] * (U.T @ Tb @ U) * sc_[None, :])
    return lw, U @ (sc_[:, None] * Vs)


def _slow_manifold_form(problem, design, chi, At, xbar0, e0, t, T_list):
    """(x0, c0, K_c, E, lw, Vs, its name) of the slow-manifold form (see
    :func:`simulate_distributed`): the cascade xbar' = A~ xbar - K_c c, c' = A_s c from
    (x0, c0), with e = E c and A_s = Vs diag(lw) Vs^{-1}; None where it does not apply (one
    leader, a split or Sylvester fixed point that does not converge, a fast part not
    negligible at the first sample)."""
    if problem.m < 2 or not chi > 0 or len(t) < 2:
        return None
    system = SlowFastSystem(problem, design, T_list)
    sp = system.split(chi)
    mu = float(np.linalg.eigvalsh(symmetric_part(sp.fast))[-1]) if sp.converged else np.inf
    if not mu < 0:
        return None
    N = problem.N
    Uc, Ur = system.basis()
    E = Uc + Ur @ sp.H                                   # e = E c on the fast manifold
    c0 = Uc.T @ e0
    r0 = Ur.T @ e0 - sp.H @ c0                           # r~ = r - H c, r~' = A_f r~
    F = np.block([[At, -design.K_hat @ E], [np.zeros((N, N)), sp.slow]])
    Bf = np.vstack([-design.K_hat @ Ur, sp.coupling])
    try:
        Y = coupling_sylvester(-F.T, sp.fast, -Bf)       # F Y - Y A_f = -B_f
    except (NumericalFailure, np.linalg.LinAlgError):
        return None
    # what is left out at t: exp(A_f t) r~(0) in r~, and through Y and E in xbar and e
    reach = np.linalg.norm(r0) * (1.0 + np.linalg.norm(Y[:N]) + np.linalg.norm(E) *
                                  np.linalg.norm(Y[N:]))
    size = max(np.linalg.norm(xbar0), np.linalg.norm(e0), np.finfo(float).tiny)
    first, last = reach * np.exp(mu * t[1]), reach * np.exp(mu * t[-1])
    if not (first <= FAST_PART_TOL * size and last <= np.finfo(float).eps * size):
        return None
    q0 = np.concatenate([xbar0, c0]) - Y @ r0
    lw, Vs = np.linalg.eig(sp.slow)
    used = (f"slow manifold, the fast part left out at most {first / size:.1e} of the "
            f"initial state from t = {t[1]:.3g} on")
    return q0[:N], q0[N:], design.K_hat @ E, E, lw, Vs, used


def _modal_cascade(la, Va, K, lw, Vw, x0, z0, t):
    """(xbar(t), z(t)) of xbar' = A~ xbar - K z, z' = Z z from (x0, z0), with
    A~ = Va diag(la) Va^{-1} and Z = Vw diag(lw) Vw^{-1}: the exact modal convolution
    int exp(A~ (t-s)) K exp(Z s) ds, stable where modes of A~ and Z nearly coincide."""
    a0 = np.linalg.solve(Va, x0)
    c0 = np.linalg.solve(Vw, z0)
    H = np.linalg.solve(Va, K @ Vw)                   # modal coupling
    Z = np.exp(np.outer(t, lw)) * c0[None, :]         # modal z(t)
    X = np.empty((len(t), len(la)), dtype=complex)
    for k, tk in enumerate(t):
        conv = (H * _phi(la[:, None], lw[None, :], tk)) @ c0
        X[k] = np.exp(la * tk) * a0 - conv
    return (X @ Va.T).real, (Z @ Vw.T).real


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
    Tb, DK = pencil_factors(problem, design, T_list)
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


def choose_chi(spec, bound, threshold, single_leader):
    """The coupling gain the distributed loop runs with, and why.

    ``spec`` is ``"paper"`` (the bound (16), ``bound``), ``"threshold"`` (twice the
    exact threshold of W^(chi), ``threshold`` as from :func:`stability_threshold`; the
    bound (16) where rounding leaves the threshold undecided) or a number. With a single leader L_1 = 0 and chi multiplies nothing: chi = 0.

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
        if threshold.threshold is not None:
            return 2.0 * threshold.threshold, "twice the exact stability threshold"
        if threshold.status == ThresholdStatus.UNDECIDED and bound is not None:
            # Theorem 2 still proves the bound (16): run there rather than not at all
            return bound, f"the bound (16): the exact threshold is undecided ({threshold.reason})"
        return None, threshold.reason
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


@dataclass(frozen=True)
class DistributedContext:
    """What every run of the distributed loop (9)-(10) of one scenario shares: the plant, the
    observer design, Theorem 1's left zero eigenvector psi_hat_1 and slowest decay rate of
    the centralized loop, the initial states xbar(0) and xhat_j(0) (m x N) and p_0 for the
    U_2 test (None: no test)."""

    problem: object
    design: object
    psi1_hat: np.ndarray = field(repr=False)
    slowest_rate: float
    xbar0: np.ndarray = field(repr=False)
    xhat0: np.ndarray = field(repr=False)
    p0: float = None


def loop_horizon(abscissa, slowest_rate, t_final=None, cap=2000.0):
    """The horizon a distributed loop is followed to: ``t_final`` if given, else
    40 / (its slowest rate: that of W^(chi), -``abscissa``, or of the centralized loop),
    at most ``cap``."""
    return t_final or settle_time(min(-abscissa, slowest_rate), cap=cap)


def distributed_run(ctx, chi, T_list=None, t_final=None, n_points=401, cap=2000.0,
                    abscissa=None):
    """Theorem 3's limit and the simulated distributed loop (9)-(10) of ``ctx``
    (:class:`DistributedContext`) for one chi (and T_j).

    The horizon is ``t_final``, else 40 / (slowest rate of the loop), capped at ``cap``.
    ``abscissa``: the spectral abscissa of W^(chi) if the caller has it (saves an
    eigendecomposition).
    """
    pr, des = ctx.problem, ctx.design
    a = (spectral_abscissa(error_matrix(pr, des, chi, T_list)) if abscissa is None
         else float(abscissa))
    if not a < 0:
        return DistributedRun(chi, a)
    T = loop_horizon(a, ctx.slowest_rate, t_final, cap)
    lim = distributed_limit(pr, des, ctx.psi1_hat, chi, ctx.xbar0, ctx.xhat0, ctx.p0,
                            T_list=T_list)
    t, xbar, err, status = simulate_distributed(pr, des, chi, ctx.xbar0, ctx.xhat0, T, n_points,
                                                T_list=T_list)
    p_sim = pattern_amplitude(xbar[-1, :pr.n], pr.alpha)
    p_pred = lim["coefficient"]   # x* = alpha, so the amplitude is the coefficient
    return DistributedRun(chi, a, lim, t, xbar, np.linalg.norm(err, axis=2), p_sim, T, status,
                          abs(p_sim - p_pred) / abs(p_pred) if p_pred else None)


#: Longest horizon of a re-run with a certified chi (modal: exact at any t).
RERUN_CAP = DEFAULTS.rerun_horizon_cap


def certified_rerun(ctx, chi, T_list=None):
    """The distributed loop re-simulated with a certified chi: does it reach Theorem 3's limit?

    The simulation is modal (exact at any t), so a chi just above its threshold, with a
    slow error mode, is followed until it settles (40 / slowest rate, at most ``RERUN_CAP``)
    rather than cut at a plotting horizon. Converges means: errors down to 1e-8 of their
    start and the limit within 1e-6. ``converges`` is None (not simulated) when the spectral
    abscissa of W^(chi) is within the rounding level 50 n eps ||W||_1 of its eigenvalues: at
    chi ~ 1e14 (the 7 x 7 grids) double precision cannot tell its sign, let alone follow
    the loop; the chi is then certified by its LMI alone.
    """
    W = error_matrix(ctx.problem, ctx.design, chi, T_list)
    a, level = abscissa_with_level(W)
    if abs(a) <= level:
        return {"converges": None, "abscissa": a, "abscissa_rounding_level": level,
                "reason": (f"not simulated: the spectral abscissa of W(chi) ({a:.1e}) is within "
                           f"the rounding level {level:.1e} of its eigenvalues, so double "
                           "precision cannot follow the loop at this chi")}
    run = distributed_run(ctx, chi, T_list, n_points=3, cap=RERUN_CAP, abscissa=a)
    if not run.hurwitz:
        return {"converges": False, "reason": f"W(chi) not Hurwitz (abscissa {run.abscissa:.3e})"}
    e, gap = run.errors, run.relative_gap
    return {"converges": bool(e[-1].max() <= DEFAULTS.error_decay * e[0].max() and gap is not None
                              and gap <= DEFAULTS.theorem_relative_gap),
            "estimation_error_final": float(e[-1].max() / e[0].max()),
            "p_predicted": run.limit["coefficient"], "p_simulated": run.p_simulated,
            "relative_gap": gap, "t_final": run.t_final, "simulation_status": run.status}

