"""Certificates of the chi ladder: every LMI point is verified independently of its solver.

A point (chi, T_j) is certified when the LMI matrix rebuilt in numpy from it has the
required sign above its rounding level (:class:`Definiteness`, :class:`ConsensusLMI`),
W^(chi) is Hurwitz where double precision can tell, and a simulation of the error system
decays. The solver's chi is inflated along ``DEFAULTS.inflation_ladder`` until one passes
(:func:`certify_inflated`).
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.linalg import abscissa_with_level
from ocp.linalg import symmetric_part as _sym
from ocp.rounding import rounding_level
from ocp.observer import consensus_basis, effective_gain, error_matrix
from ocp.settings import DEFAULTS
from ocp.errors import InputError, reraise_input_error

from ..closed_form import closed_form_fixed_T, codesign_base, consensus_reduction
from ..rung import RungResult, RungStatus
from .formation import coupling_parts, drift_rounding, w_parts
from .verify import lyapunov_verdict

__all__ = ["Definiteness", "direct_definiteness", "power_of_two", "ConsensusLMI",
           "certify", "certify_inflated", "lyapunov_certificate", "certified_closed_form_fixed_T",
           "certify_codesign", "INFLATION_LADDER", "rung_proof", "UNSTRUCTURED_MAX_DIM",
           "consensus_basis_factor", "unit_lyapunov_solution"]

#: Largest m(n+m) at which a rung whose own Lyapunov matrix does not decide is tried with the
#: unstructured one, P of W^T P + P W = -I (a dense Lyapunov solve).
UNSTRUCTURED_MAX_DIM = 640


@dataclass(frozen=True)
class Definiteness:
    """How far one LMI block is from losing its sign, against what rounding could do to it.

    ``margin`` is the extreme eigenvalue with the required sign (> 0: definite), ``norm`` the
    norm of the matrix whose eigenvalues were taken and ``level`` the rounding level in the
    same coordinates: the sign is trusted only when ``margin > level``. ``basis`` says in
    which coordinates the eigenvalues were taken.

    Attributes
    ----------
    margin : float
        The extreme eigenvalue with the required sign.
    norm : float
        The norm of the matrix whose eigenvalues were taken.
    level : float
        The rounding level in the same coordinates.
    dim : int
        The block's order.
    basis : str
        The coordinates ("original", or the consensus basis).
    """

    margin: float
    norm: float
    level: float
    dim: int
    basis: str = "original"

    @property
    def relative(self):
        return self.margin / self.norm

    @property
    def decided(self):
        return self.margin > self.level or self.margin < -self.level


def direct_definiteness(M, sign, basis="original"):
    """Extreme eigenvalue of ``M`` against 50 n eps ||M|| (a backward-stable eigvalsh is exact
    for a matrix within about n eps ||M|| of M)."""
    ev = np.linalg.eigvalsh(_sym(M))
    nrm = max(float(np.abs(ev).max()), 1e-300)
    extreme = float(ev.min() if sign > 0 else -ev.max())
    return Definiteness(extreme, nrm, rounding_level(len(ev), nrm), len(ev), basis)


def power_of_two(x):
    """The power of two nearest to x > 0 (a scaling by it is exact in floating point)."""
    return float(2.0 ** np.round(np.log2(x)))


@dataclass(frozen=True)
class ConsensusLMI:
    """The LMI ``base - 2 c (L_1 (x) I_N) < 0``, decided in the consensus basis.

    With U = [U_c, U_r] (:func:`consensus_basis`), U_c spanning the kernel 1_m (x) R^N of
    the coupling, the congruence U^T (.) U gives ``[[B_cc, B_cr], [B_rc, B_rr - 2 c D]]``,
    D = diag(mu) (x) I. By Sylvester's law of inertia the LMI holds iff B_cc < 0 and
    ``2 c I - D^{-1/2} S D^{-1/2} > 0``, S = B_rr - B_rc B_cc^{-1} B_cr. Both are O(1)
    relative to their own norms, while the matrix itself has norm ~ 2 c mu_max: for
    chi ~ 1e14 its eigenvalues near B_cc (~ 1/m) lie below the rounding level of that
    norm and cannot be decided directly. Each level
    bounds the rounding of the terms that formed the reduced matrix; the coupling's
    departure from an exact kernel (|L_1 1|, zero for integer weights) and from an exactly
    diagonal D in the computed basis are added to it.
    The unreduced test is sound too and decides where c is moderate.

    Attributes
    ----------
    base : ndarray
        The LMI without its coupling term, mN x mN.
    L1 : ndarray
        The leader graph's Laplacian, m x m.
    N : int
        The order of each leader's block.
    c : float
        The coupling's weight.
    """

    base: np.ndarray
    L1: np.ndarray
    N: int
    c: float

    def definiteness(self, sign=-1):
        """The better (margin over level) of :meth:`reduced` and :meth:`direct`: both are
        sound, and where c is small the reduction's terms (B_rc B_cc^-1 B_cr) can cost it
        more than the direct test's norm does."""
        if sign != -1:
            raise InputError("ConsensusLMI states a negative definite condition")
        return max(self.reduced(), self.direct(), key=lambda d: d.margin / d.level)

    def reduced(self):
        """The test in the consensus basis (see the class docstring)."""
        base = _sym(self.base)
        nb = float(np.linalg.norm(base, "fro"))
        red = consensus_reduction(base, self.L1, self.N)
        Bcr, dh = red.B_cr, red.dh
        cc = direct_definiteness(red.B_cc, -1, "consensus block")
        # B_cc is formed from base: its rounding is relative to ||base||, not to ||B_cc||
        cc = Definiteness(cc.margin, cc.norm, rounding_level(cc.dim, nb), cc.dim, cc.basis)
        if not cc.margin > cc.level:
            return cc
        R = 2 * self.c * np.eye(dh.size) - red.S_scaled
        rr = direct_definiteness(R, +1, "consensus complement, scaled by D^-1/2")
        kernel_res = float(np.abs(self.L1 @ np.ones(self.L1.shape[0])).max())
        inv_cc = 1.0 / cc.margin
        terms = (nb + np.linalg.norm(Bcr, "fro") ** 2 * inv_cc) * dh.max() ** 2 + 2 * self.c
        coupling = 2 * self.c * kernel_res * (1 + np.linalg.norm(Bcr, "fro") * inv_cc) \
            * dh.max() ** 2
        # U_r^T (L_1 (x) I) U_r is diag(mu) (x) I only up to the rounding of the computed
        # basis: its off-diagonal part E, times 2 c, is what replacing it by D leaves out
        _, Vr, mu1 = consensus_basis(self.L1, 1)
        E = Vr.T @ self.L1 @ Vr - np.diag(mu1)
        basis = 2 * self.c * float(np.linalg.norm(E, 2)) / float(mu1.min())
        level = max(rr.level, rounding_level(rr.dim, terms) + coupling + basis)
        return Definiteness(rr.margin, rr.norm, level, rr.dim, rr.basis)

    def direct(self):
        """The unreduced test of the same matrix (decides when c is moderate)."""
        return direct_definiteness(self.base - 2 * self.c * np.kron(self.L1, np.eye(self.N)), -1)


def _block_definiteness(B, sign):
    return B.definiteness(sign) if hasattr(B, "definiteness") else direct_definiteness(B, sign)


def _hurwitz_check(W, checks):
    """The spectral abscissa of W^(chi), and whether double precision can decide its sign.

    An abscissa within the rounding level of :func:`ocp.linalg.abscissa_with_level` (chi ~
    1e14 on the 7 x 7 grids makes ||W|| ~ 1e17) does not decide stability. Returns
    (abscissa, decided).
    """
    a, level = abscissa_with_level(W)
    checks["error_spectral_abscissa"] = a
    checks["error_abscissa_rounding_level"] = level
    return a, abs(a) > level


def certify(problem, design, key, chi, T_list, lmi_matrix, sign, t_sim=None, rng_seed=0):
    """Independent verification of a chi certificate.

    ``lmi_matrix`` is the LMI's matrix rebuilt in numpy from the returned point: an array,
    a :class:`ConsensusLMI`, or a tuple of them (a block-diagonal LMI, each block judged
    against its own norm); ``sign`` is +1 (must be positive definite) or -1 (negative
    definite). Checks: (1) the extreme eigenvalue of every block has the required sign
    above its rounding level (:class:`Definiteness`); (2) W^(chi) built from the T_j is
    Hurwitz; (3) a simulation of the error system from a seeded random e(0) decays by
    1e-3 over 20 / rate. The LMI is a Lyapunov inequality for W^(chi), so (1) alone
    implies (2): when the eigenvalues of W^(chi) are below the rounding level of its norm
    (:func:`_hurwitz_check`), (2) and (3) cannot be carried out in double precision, the
    certificate rests on (1) and the reason says so; an abscissa decidedly >= 0 rejects.
    """
    checks = {}
    blocks = lmi_matrix if isinstance(lmi_matrix, (tuple, list)) else (lmi_matrix,)
    worst = min((_block_definiteness(B, sign) for B in blocks), key=lambda d: d.margin / d.level)
    rel = worst.relative
    checks["lmi_extreme_eigenvalue_relative"] = float(rel)
    checks["lmi_rounding_level_relative"] = float(worst.level / worst.norm)
    checks["lmi_basis"] = worst.basis
    level = worst.level / worst.norm
    where = "" if worst.basis == "original" else f" (in the {worst.basis})"
    if worst.margin <= worst.level:   # the sign must stand above the rounding level
        kind = "positive" if sign > 0 else "negative"
        if worst.margin > -worst.level:
            return False, (f"LMI margin {rel:.1e} of its norm ({worst.margin:.2e} of "
                           f"{worst.norm:.2e}){where} is within the rounding level {level:.1e}: "
                           f"{kind} definiteness cannot be decided in double precision"), checks
        return False, f"LMI matrix not {kind} definite at the " \
                      f"returned point{where} (extreme eigenvalue {worst.margin:.2e}, norm " \
                      f"{worst.norm:.2e})", checks
    # W's eigenvalues cost more than the LMI's test: only for an LMI that passed it
    W = error_matrix(problem, design, chi, T_list)
    a, decided = _hurwitz_check(W, checks)
    if decided and a >= 0:
        return False, f"W(chi) not Hurwitz (spectral abscissa {a:.2e})", checks
    if not decided:
        checks["hurwitz"] = "by the LMI's Lyapunov inequality"
        return True, (f"LMI eigenvalues{where} above their rounding level; W(chi)'s spectral "
                      f"abscissa ({a:.1e}) is within its rounding level "
                      f"{checks['error_abscissa_rounding_level']:.1e}, so Hurwitz rests on the "
                      "LMI's Lyapunov inequality and no simulation is run"), checks
    T = t_sim or 20.0 / (-a)
    e0 = np.random.default_rng(rng_seed).normal(size=W.shape[0])
    w, V = np.linalg.eig(W)
    eT = (V @ (np.exp(w * T) * np.linalg.solve(V, e0))).real
    ratio = float(np.linalg.norm(eT) / np.linalg.norm(e0))
    checks["simulated_decay"] = ratio
    checks["simulated_time"] = T
    if not ratio < 1e-3:
        return False, f"simulated error did not decay (ratio {ratio:.2e} after {T:.3g})", checks
    return True, "LMI eigenvalues, Hurwitz W(chi) and a simulation agree", checks


def unit_lyapunov_solution(W):
    """The symmetric part of P with W^T P + P W = -I (Bartels-Stewart, scipy): a candidate
    Lyapunov matrix for W, to be proven or disproven elsewhere. Raises as scipy does."""
    return _sym(sla.solve_continuous_lyapunov(W.T, -np.eye(W.shape[0])))


def lyapunov_certificate(problem, design, chi, T_list=None):
    """Certify that W^(chi) is Hurwitz by a full Lyapunov matrix (not the LMIs' structured V).

    Solves W^T P + P W = -I and accepts when P is positive definite above the
    rounding level (50 n eps ||P||) and the equation's relative residual
    ||W^T P + P W + I|| / (2 ||W|| ||P|| + 1) is below 1e-10. This certifies the
    loop at chi for the given T_j; it is no statement about any LMI.
    Returns (ok, checks).
    """
    W = error_matrix(problem, design, chi, T_list)
    n = W.shape[0]
    P = unit_lyapunov_solution(W)
    nP = np.linalg.norm(P, 2)
    res = np.linalg.norm(W.T @ P + P @ W + np.eye(n), 2) / (2 * np.linalg.norm(W, 2) * nP + 1)
    lmin = float(np.linalg.eigvalsh(P).min())
    checks = {"P_min_eigenvalue_relative": lmin / nP, "lyapunov_relative_residual": float(res)}
    ok = bool(lmin > rounding_level(n, nP) and res <= 1e-10)
    return ok, checks


INFLATION_LADDER = DEFAULTS.inflation_ladder


def certified_closed_form_fixed_T(problem, design):
    """The closed form of (14) for the paper's T, inflated and certified like an LMI point.

    The matrix Phi - 2 chi (L_1 (x) I) only decreases with chi, so the certified
    chi holds for every larger chi too (a tail for :func:`lmi.chains.chain.lyapunov_chain`).
    Returns a :class:`lmi.rung.RungResult` with key ``closed_form_fixed_T``.
    """
    t0 = clock.now()
    chi_star = closed_form_fixed_T(design, problem.N)[0]
    c, ok, why, checks = certify_inflated(problem, design, "closed_form_fixed_T", chi_star, None,
                                         lambda c: ConsensusLMI(design.Phi, design.L1,
                                                                problem.N, c), -1)
    T_list = [design.T] * problem.m
    return RungResult("closed_form_fixed_T", c, effective_gain(c, T_list), ok,
                      clock.now() - t0, why, solver="closed form", status=RungStatus.OPTIMUM,
                      T_list=T_list, checks=checks, solver_status="closed form")


def certify_inflated(problem, design, key, chi_star, T_list, build, sign):
    """Certify chi*(1 + delta) for the smallest delta of ``INFLATION_LADDER`` that passes;
    ``build(chi)`` is the LMI matrix (or blocks) at chi. Returns (chi, ok, reason, checks) of
    the first that passed, else of the last tried."""
    last = (False, "not tried", {})
    for delta in INFLATION_LADDER:
        c = chi_star * (1 + delta)
        ok, why, checks = certify(problem, design, key, c, T_list, build(c), sign)
        checks["inflation"] = delta
        last = (ok, why, checks, c)
        if ok or checks.get("lmi_basis") == "consensus block":
            # the consensus block does not depend on chi: a larger chi cannot pass it
            break
    return last[3], last[0], last[1], last[2]


def certify_codesign(problem, design, key, chi_value, T_list, solver_status, t0, checks0=None,
                     Y=None, **point):
    """Certify a co-design point (chi, T_j[, Y]) independently of the solver that returned it.

    ``point`` holds the :class:`lmi.rung.RungResult` fields that say what kind of point it
    is (``status``, ``restriction``, ``limit``, ``solver``).

    With the consensus term Y (common T) the Lyapunov matrix is
    P = I (x) T + 1 1^T (x) Y; the blocks checked are P W + W^T P < 0 at chi and P > 0,
    each with the rounding margin of its own norm.
    """
    N, m = problem.N, problem.m
    if Y is not None:
        P = sla.block_diag(*T_list) + np.kron(np.ones((m, m)), Y)
        Dk = error_matrix(problem, design, 0.0)           # W0 = blkdiag(Abar - F_j C_j) + K
        base = P @ Dk + Dk.T @ P
        build = lambda c: (ConsensusLMI(base, design.L1, N, c), -P)  # noqa: E731  (two blocks)
    else:
        base = codesign_base(problem, design, T_list)
        build = lambda c: ConsensusLMI(base, design.L1, N, c)  # noqa: E731
    c, ok, why, checks = certify_inflated(problem, design, key, chi_value, T_list, build, -1)
    if Y is not None:
        checks["consensus_term_norm_relative"] = float(np.linalg.norm(Y, 2)
                                                       / np.linalg.norm(T_list[0], 2))
    checks.update(checks0 or {})
    tmin = [np.linalg.eigvalsh(T).min() for T in T_list]
    checks["T_min_eigenvalue"] = float(min(tmin))
    if ok and min(tmin) < 1 - 1e-6:
        ok, why = False, f"T_j >= I violated at the returned point (min eigenvalue {min(tmin):.3e})"
    return RungResult(key, c, effective_gain(c, T_list), ok, clock.now() - t0, why, T_list=T_list,
                      checks=checks, Y=Y, solver_status=solver_status, **point)



def consensus_basis_factor(L1):
    """S_m = [1, e_2, ..., e_m] and S_m^T L_1 S_m = blkdiag(0, L_1[1:, 1:]), or None where L_1
    is not an integer matrix with zero row sums (then the product would not be exact).

    With S = S_m (x) I_N, S^T (L_1 (x) I) S has the consensus direction 1_m (x) R^N as its
    first block row and column, where it vanishes exactly: the coupling of eq. (26) does not
    enter that block at all (:func:`lmi.proofs.verify.lyapunov_verdict`).
    """
    L1 = np.asarray(L1, dtype=float)
    m = L1.shape[0]
    if (m < 2 or not np.array_equal(L1, np.round(L1)) or np.abs(L1).max() > 2 ** 20
            or np.any(L1 @ np.ones(m))):
        return None
    Sm = np.eye(m)
    Sm[:, 0] = 1.0
    return Sm, Sm.T @ L1 @ Sm        # small integers: exact


def _consensus_verdict(W0, E0, X, L1, chi, N):
    """lyapunov_verdict on X (blkdiag(T_j), or with the consensus term as a second part) in
    the consensus basis, W_0 within E_0 of the design's, or None where L_1 has no exact
    one."""
    f = consensus_basis_factor(L1)
    if f is None:
        return None
    Sm, LS = f
    C = np.kron((2.0 * chi) * LS, np.eye(N))     # 2 chi is exact, one rounding per entry
    C = (C + C.T) / 2
    return lyapunov_verdict(W0, X, offset=C, offset_error=np.abs(C) * (2.0 ** -53 * 1.01),
                            W_error=E0, basis=Sm)


def rung_proof(problem, design, chi, T_list=None, Y=None):
    """A proof that W^(chi) for these T_j is Hurwitz, about the floats of the design and of
    the returned point: :func:`lmi.proofs.verify.lyapunov_verdict` with the rung's own Lyapunov
    matrix X = blkdiag(T_j) (+ 1 1^T (x) Y for a common-T co-design with its consensus term
    Y), first in the consensus basis, then in the original one, then, where neither proves
    it (m(n+m) up to :data:`UNSTRUCTURED_MAX_DIM`), with P of W^T P + P W = -I.

    With X = blkdiag(T_j), X W^(chi) = X W^(0) - chi (L_1 (x) I) exactly (eq. 26), so the
    inequality is posed on W^(0) with the coupling 2 chi (L_1 (x) I) as its offset: no
    T_j^{-1} is formed, and the verdict is about the exact W^(chi) of these T_j. The term
    1 1^T (x) Y adds nothing to the coupling (1^T L_1 = 0), and it is passed as a second part
    of X, so that no sum rounds. In the consensus basis (:func:`consensus_basis_factor`) the
    O(chi) coupling and the O(1) consensus block are apart, so a diagonal scaling resolves
    both; the original basis can also prove the inequality false. The unstructured P is built
    from W^(chi) as formed in double and tested on the exact W^(chi), formed error-free
    (:func:`lmi.proofs.formation.w_parts`). W_0's own rounding is counted everywhere
    (:func:`lmi.proofs.formation.drift_rounding`). Independent of the LMI's assembly, its
    reduction and its solver: only the returned point enters. Returns (Verdict, the
    Lyapunov matrix's name).
    """
    m, N = problem.m, problem.N
    _, W0, E0 = drift_rounding(problem, design)      # W_0 exactly, as a multi-float
    Ts = [design.T] * m if T_list is None else list(T_list)
    X = sla.block_diag(*[(T + T.T) / 2 for T in Ts])     # exactly symmetric in floating point
    # 1 1^T (x) Y drops out of the coupling only when every T_j is the same T
    if Y is not None and all(np.array_equal(T, Ts[0]) for T in Ts):
        Xy = np.kron(np.ones((m, m)), (Y + Y.T) / 2)
        v = _consensus_verdict(W0, E0, (X, Xy), design.L1, chi, N)
        if v is not None and v.holds is True:
            return v, "blkdiag(T_j) + 1 1^T (x) Y in the consensus basis"
    v = _consensus_verdict(W0, E0, X, design.L1, chi, N)
    if v is not None and v.holds is True:
        return v, "blkdiag(T_j) in the consensus basis"
    C = (2.0 * chi) * np.kron(design.L1, np.eye(N))
    C = (C + C.T) / 2
    c_err = float(np.finfo(float).eps) * float(np.linalg.norm(C, "fro")) * 1.01
    v = lyapunov_verdict(W0, X, offset=C, offset_error=c_err, W_error=E0)
    name = "blkdiag(T_j)"
    if v.holds is not True and W0[0].shape[0] <= UNSTRUCTURED_MAX_DIM:
        W = error_matrix(problem, design, chi, T_list)
        try:
            P = unit_lyapunov_solution(W)
        except (np.linalg.LinAlgError, ValueError) as exc:
            reraise_input_error(exc)
            return v, name
        # the verdict is about the exact W(chi): formed error-free from the inverses in
        # triple-double, every rounding in its bound
        Wx, E = w_parts(coupling_parts(problem, design, T_list), chi)
        v2 = lyapunov_verdict(Wx, P, W_error=E)
        if v2.holds is True or v.holds is None:
            v, name = v2, "P of W^T P + P W = -I"
    return v, name
