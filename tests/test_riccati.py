import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import assume, given
from hypothesis import strategies as st

from ocp import (InvalidMatrixError, NotStabilizableError, care_residual,
                 minimal_psd_riccati)
from ocp.assumptions import check_assumptions
from ocp.linalg import unobservable_subspace
from ocp.riccati import HAVE_EXTENDED, extended_defect_correction

from .problems import (boundary_led_stripes, carex_cases, double_integrator,
                       hidden_integrators, scalar_riccati)
from .strategies import pattern_problems


def _rotate(rng, A, B, Q):
    U, _ = np.linalg.qr(rng.normal(size=A.shape))
    return U @ A @ U.T, U @ B, U @ Q @ U.T, U


def test_closed_form_decoupled_with_hidden_integrators(rng):
    # x1' = v1 with weight q (P = sqrt(q r)); x2' = v2 and x3' = x2 + ... unobserved: P = 0 there
    A, B, Q, R, P = hidden_integrators(3.0, 2.0)
    Ar, Br, Qr, U = _rotate(rng, A, B, Q)
    res = minimal_psd_riccati(Ar, Br, Qr, R)
    P_exact = U @ P @ U.T
    assert res.status == "optimal"
    assert res.unobservable_dim == 2
    np.testing.assert_allclose(res.P, P_exact, atol=1e-12)
    assert res.unique_psd


def test_double_integrator_closed_form():
    A, B, Q, R, P = double_integrator()
    res = minimal_psd_riccati(A, B, Q, R)
    np.testing.assert_allclose(res.P, P, atol=1e-13)
    assert res.unobservable_dim == 0


@pytest.mark.parametrize("a, unique", [(1.0, False), (0.0, True), (-1.0, True)])
def test_scalar_uniqueness(a, unique):
    # x' = a x + v, Q = 0: PSD solutions are P = 0 and, if a > 0, P = 2a
    A, B, Q, R, sols = scalar_riccati(a)
    res = minimal_psd_riccati(A, B, Q, R)
    assert res.P[0, 0] == min(sols)
    assert res.unique_psd is unique and len(sols) == (1 if unique else 2)
    for p in sols:
        assert care_residual(A, B, Q, R, np.array([[p]]))[0, 0] == 0


def test_paper_against_regularised_stabilizing_limit(paper):
    pr = paper.problem
    res = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    # P_eps: stabilizing solution with Qbar + eps I; decreases to P^- as eps -> 0 (the only
    # unobservable mode is at 0, so maximal and minimal PSD solutions coincide)
    gaps = []
    for eps in (1e-2, 1e-4, 1e-6, 1e-8):
        Pe = sla.solve_continuous_are(pr.Abar, pr.Bbar, pr.Qbar + eps * np.eye(pr.N), pr.R)
        gaps.append(np.linalg.norm(Pe - res.P) / np.linalg.norm(res.P))
        assert np.linalg.eigvalsh(Pe - res.P).min() > -1e-8 * np.linalg.norm(res.P)
    assert all(g2 < g1 for g1, g2 in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-3


def test_paper_requirements(paper):
    pr = paper.problem
    res = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    assert res.status == "optimal" and res.relative_residual <= 1e-10
    assert res.unobservable_dim == 1 and res.unique_psd
    # Lemma 4: P psi_1 = 0; psi_1 spans the unobservable subspace
    assert np.linalg.norm(res.P @ pr.psi1) <= 1e-10 * np.linalg.norm(res.P) * np.linalg.norm(pr.psi1)
    u = res.unobservable_basis[:, 0]
    assert abs(abs(u @ pr.psi1) / np.linalg.norm(pr.psi1) - 1) < 1e-12
    At = pr.Abar - pr.Bbar @ res.gain
    z = res.closed_loop_eigenvalues[np.argmin(np.abs(res.closed_loop_eigenvalues))]
    assert abs(z) <= 1e-12 * np.linalg.norm(At, 2)
    assert np.sort(res.closed_loop_eigenvalues.real)[-2] < -0.1


@given(pattern_problems())
def test_random_pattern_problems(pr):
    diag = check_assumptions(pr)
    assume(diag["controllable"].holds and diag["observable"].holds)
    res = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    assert res.status == "optimal", res.message
    assert res.min_eigenvalue >= -1e-10 * np.linalg.norm(res.P, 2)
    # Lemma 3 under Assumptions 1-3: exactly one zero eigenvalue, the rest in the open LHP
    w = res.closed_loop_eigenvalues
    nrm = np.linalg.norm(pr.Abar - pr.Bbar @ res.gain, 2)
    assert np.sum(np.abs(w) <= 1e-9 * nrm) == 1
    assert np.sort(w.real)[-2] < -1e-9 * nrm
    assert res.unobservable_dim == 1
    assert np.linalg.norm(res.P @ pr.psi1) <= 1e-9 * np.linalg.norm(res.P) * np.linalg.norm(pr.psi1)


def test_unobservable_subspace_against_pbh(rng):
    # block-diagonal system with a known hidden block, rotated
    A = np.diag([-1.0, 2.0, 0.5, 3.0]); C = np.array([[1.0, 1.0, 0, 0]])
    Ar, _, _, U = _rotate(rng, A, np.zeros((4, 1)), np.eye(4))
    N = unobservable_subspace(Ar, C @ U.T)
    assert N.shape[1] == 2
    np.testing.assert_allclose(np.linalg.svd(N.T @ U[:, 2:])[1], 1, atol=1e-12)


def test_not_stabilizable_is_reported():
    with pytest.raises(NotStabilizableError, match="uncontrollable eigenvalue"):
        minimal_psd_riccati(np.diag([1.0, -1.0]), [[0.0], [1.0]], np.eye(2), [[1.0]])


@pytest.mark.parametrize("args, name", [
    ((np.ones((2, 3)), np.ones((2, 1)), np.eye(2), np.eye(1)), "A must be square"),
    ((np.eye(2), np.ones((3, 1)), np.eye(2), np.eye(1)), "B must have 2 rows"),
    ((np.eye(2), np.ones((2, 1)), np.eye(3), np.eye(1)), "Q must be 2x2"),
    ((np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2)), "R must be 1x1"),
    ((np.eye(2), np.ones((2, 1)), [[1, 2], [0, 1]], np.eye(1)), "Q must be symmetric"),
    ((np.eye(2), np.ones((2, 1)), -np.eye(2), np.eye(1)), "Q must be positive semi-definite"),
    ((np.eye(2), np.ones((2, 1)), np.eye(2), [[0.0]]), "R must be positive definite"),
    ((np.eye(2) * np.nan, np.ones((2, 1)), np.eye(2), [[1.0]]), "A has non-finite"),
])
def test_validator_names_the_bad_matrix(args, name):
    with pytest.raises(InvalidMatrixError, match=name):
        minimal_psd_riccati(*args)


# CAREX examples with (A, Q) observable, per-case tolerance: the minimal PSD solution is then
# the stabilizing one, and must agree with scipy's and leave a small residual.
@pytest.mark.parametrize("name, A, B, Q, R, tol", list(carex_cases()))
def test_carex_cases(name, A, B, Q, R, tol):
    res = minimal_psd_riccati(A, B, Q, R)
    Ps = sla.solve_continuous_are(A, B, Q, R)
    assert res.relative_residual < tol
    assert np.linalg.norm(res.P - Ps) / np.linalg.norm(Ps) < tol * 1e2


def _residual_extended(A, B, Q, R, P):
    # the residual of eq. (7) formed independently in numpy's extended type
    L = np.longdouble
    A_, B_, Q_, P_ = (np.asarray(M, dtype=L) for M in (A, B, Q, P))
    PB = P_ @ B_
    res = A_.T @ P_ + P_ @ A_ - PB @ np.asarray(np.linalg.inv(R), dtype=L) @ PB.T + Q_
    return float(np.linalg.norm(res.astype(float)) / np.linalg.norm(P))


@pytest.mark.skipif(not HAVE_EXTENDED, reason="no extended precision type on this platform")
def test_extended_defect_correction_recovers_a_perturbed_solution(rng):
    # from a P_o perturbed by 1e-7 relative, the refinement must return to the CARE's solution
    # found independently by scipy's Schur method (it succeeds on this 5 x 5 grid)
    pr = boundary_led_stripes(5, 5)
    A, B, Q, R = pr.Abar, pr.Bbar, pr.Qbar, pr.R
    ref = minimal_psd_riccati(A, B, Q, R)
    Un = ref.unobservable_basis
    Uo = sla.qr(Un, mode="full")[0][:, Un.shape[1]:]
    Po = Uo.T @ ref.P @ Uo
    E = rng.normal(size=Po.shape)
    Pbad = Po + 1e-7 * np.linalg.norm(Po, 2) * (E + E.T) / 2
    P, rel, hist = extended_defect_correction(A, B, Q, R, Uo, Pbad)
    assert hist[0] > 1e-9 and rel <= 1e-13
    assert _residual_extended(A, B, Q, R, P) <= 1e-13
    assert np.linalg.norm(P - ref.P, 2) <= 1e-9 * np.linalg.norm(ref.P, 2)


def _residual_exact(A, B, Q, P, R=None):
    # eq. (7) in rational arithmetic (R 1 x 1, 2 x 2 or None = I): the true residual of the
    # stored float P
    from fractions import Fraction
    n = A.shape[0]
    F = lambda M: [[Fraction(float(v)) for v in row] for row in M]  # noqa: E731
    Af, Bf, Qf, Pf = F(A), F(B), F(Q), F(P)
    mul = lambda X, Y: [[sum(X[i][k] * Y[k][j] for k in range(len(Y)))  # noqa: E731
                         for j in range(len(Y[0]))] for i in range(len(X))]
    PB = mul(Pf, Bf)
    AtP = mul([list(r) for r in zip(*Af)], Pf)
    if R is None:
        Ri = [[Fraction(int(i == j)) for j in range(B.shape[1])] for i in range(B.shape[1])]
    else:
        (a, b), (c, d) = F(R)
        det = a * d - b * c
        Ri = [[d / det, -b / det], [-c / det, a / det]]
    quad = mul(mul(PB, Ri), [list(r) for r in zip(*PB)])
    res = np.array([[float(AtP[i][j] + AtP[j][i] - quad[i][j] + Qf[i][j]) for j in range(n)]
                    for i in range(n)])
    return np.linalg.norm(res) / np.linalg.norm(P)


@given(seed=st.integers(0, 2**32 - 1), log_eps=st.integers(-14, 0), general_r=st.booleans())
def test_dual_multifloat_route_has_a_tiny_exact_residual(seed, log_eps, general_r):
    # weak inputs (B ~ eps) make ||P|| ~ 1/eps^2, up to 1e28; e_n is an unobservable,
    # A-invariant direction (as psi_1 in the paper), so the route must work on U_o.
    # Double-double up to ||P|| ~ 1e18, triple-double beyond.
    from ocp.multifloat import unit_roundoff
    from ocp.riccati import dual_multifloat_riccati
    rng = np.random.default_rng(seed)
    n = 6
    A = rng.normal(size=(n, n))
    A[:-1, -1] = 0.0
    A[-1, -1] = 0.0
    B = 10.0 ** log_eps * rng.normal(size=(n, 2))
    Q = np.diag([1.0] * (n - 1) + [0.0])
    Uo = np.eye(n)[:, :-1]
    # R = I or a random SPD 2 x 2 weight
    L = np.tril(rng.uniform(0.3, 2.0, (2, 2))) if general_r else np.eye(2)
    R = L @ L.T
    terms = 2 if log_eps >= -9 else 3
    P, X, w_obs, notes = dual_multifloat_riccati(A, B, Q, R, Uo, terms=terms)
    assert P is not None, notes
    # the route's floor is ~u ||P|| ||A|| (the dual residual's rounding, mapped through
    # P Res_dual P), above the rounding of P itself (~eps ||A - G P||)
    Acl = A - B @ np.linalg.solve(R, B.T @ P)
    bound = max(100 * unit_roundoff(terms) * np.linalg.norm(P, 2) * n,
                10 * np.finfo(float).eps * np.linalg.norm(Acl, 2), 1e-14)
    assert _residual_exact(A, B, Q, P, R) <= bound
    nP = np.linalg.norm(P, 2)
    # P's small eigenvalues carry the same floor, relative to ||P||
    assert np.linalg.eigvalsh(P).min() >= -max(bound, 1e-13) * nP
    assert np.linalg.norm(P[:, -1]) <= 1e-14 * nP
    # the reported closed-loop spectrum (from the dual) against A - B B^T P formed directly
    # (no cancellation here: B is uniformly small, so double precision resolves it)
    Acl = Acl[:-1, :-1]
    w_direct = np.sort_complex(np.linalg.eigvals(Acl))
    assert w_direct.real.max() < 0
    assert np.allclose(np.sort_complex(w_obs), w_direct, rtol=1e-6, atol=1e-9 * np.abs(w_direct).max())


def test_dual_multifloat_route_agrees_with_scipy_where_scipy_is_accurate():
    # 5 x 5 boundary-led stripes: scipy's Schur solve on the observable part succeeds
    from ocp.riccati import dual_multifloat_riccati
    pr = boundary_led_stripes(5, 5)
    A, B, Q, R = pr.Abar, pr.Bbar, pr.Qbar, pr.R
    Un = unobservable_subspace(A, Q)
    Uo = sla.qr(Un, mode="full")[0][:, Un.shape[1]:]
    Po_scipy = sla.solve_continuous_are(Uo.T @ A @ Uo, Uo.T @ B, Uo.T @ Q @ Uo, R)
    P_scipy = Uo @ Po_scipy @ Uo.T
    P, X, w_obs, notes = dual_multifloat_riccati(A, B, Q, R, Uo)
    assert np.linalg.norm(P - P_scipy) <= 1e-10 * np.linalg.norm(P_scipy)
    assert _residual_extended(A, B, Q, R, P) <= 1e-14


def test_boundary_led_12x22_solved_where_no_double_start_exists():
    # N = 308, ||P-|| ~ 1e16 ~ 1/eps: scipy's CARE fails, the Hamiltonian's stable subspace
    # gives a non-stabilizing P, so no double-precision start exists; the double-double dual
    # route must give a P whose residual, formed independently in 80-bit precision, is below
    # 1e-10, PSD, with psi_1's zero mode kept (larger grids, up to ||P-|| ~ 1e22, are studied
    # in benchmarks/riccati_scaling.py)
    pr = boundary_led_stripes(12, 22)
    A, B, Q, R = pr.Abar, pr.Bbar, pr.Qbar, pr.R
    with pytest.raises((np.linalg.LinAlgError, ValueError)):
        sla.solve_continuous_are(A, B, Q, R)
    res = minimal_psd_riccati(A, B, Q, R)
    assert res.status == "optimal", res.message
    assert res.method == "dual-double-double"
    assert np.linalg.norm(res.P, 2) > 1e15
    if HAVE_EXTENDED:
        assert _residual_extended(A, B, Q, R, res.P) <= 1e-10
    assert res.min_eigenvalue >= -1e-10 * np.linalg.norm(res.P, 2)
    # the reported spectrum (observable part from the dual) against A - B K in double: the
    # zero mode to rounding of ||A - B K|| and the slowest stable mode to 1e-5
    Acl = A - B @ res.gain
    w = np.linalg.eigvals(Acl)
    w = w[np.argsort(-w.real)]
    assert abs(w[0]) <= 1e-12 * np.linalg.norm(Acl, 2) and abs(res.closed_loop_eigenvalues[0]) <= 1e-12
    assert res.closed_loop_eigenvalues[1].real < 0
    assert abs(w[1] - res.closed_loop_eigenvalues[1]) <= 1e-5 * abs(w[1])


def test_minimal_psd_riccati_escalates_to_triple_double():
    # inputs of size 1e-12 make ||P|| ~ 1e24: double-double's floor (~1e-32 ||P|| ||A||) is
    # above 1e-10, so the solver must repeat the dual route in triple-double; the stored P's
    # residual is checked exactly in rationals
    rng = np.random.default_rng(7)
    n = 6
    A = rng.normal(size=(n, n))
    A[:-1, -1] = 0.0
    A[-1, -1] = 0.0
    assert np.linalg.eigvals(A).real.max() > 0
    B = 1e-12 * rng.normal(size=(n, 2))
    Q = np.diag([1.0] * (n - 1) + [0.0])
    res = minimal_psd_riccati(A, B, Q, np.eye(2))
    assert res.status == "optimal", res.message
    assert res.method == "dual-triple-double", res.notes
    assert np.linalg.norm(res.P, 2) > 1e22
    assert _residual_exact(A, B, Q, res.P) <= 1e-13
    assert res.unobservable_dim == 1 and np.linalg.norm(res.P[:, -1]) <= 1e-14 * np.linalg.norm(res.P)
