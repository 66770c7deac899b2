"""ocp.observer.slow_fast against the spectrum of W(chi) itself (a second method), on the
paper's 3 x 3 grid and on random connected graphs."""

from types import SimpleNamespace

import numpy as np
import pytest

from lmi.proofs.formation import coupling_parts, w_parts
from lmi.proofs import split_verdict as sv
from lmi.proofs.split_verdict import split_verdict
from ocp.observer import error_matrix, stability_threshold
from ocp.observer.slow_fast import SlowFastSystem

from .problems import design_of
from .strategies import observer_cases



@pytest.fixture(scope="module")
def paper_split(paper):
    pr = paper.problem
    des = design_of(pr)
    return pr, des, stability_threshold(pr, des), SlowFastSystem(pr, des)


def _matched(a, b):
    """Largest distance from an eigenvalue of a to its nearest in b, relative to max |b|."""
    return max(np.abs(b - x).min() for x in a) / np.abs(b).max()


def test_the_split_has_the_eigenvalues_of_w(paper_split):
    """eig(A_s) and eig(A_f) together are numpy's eigenvalues of the full W(chi)."""
    pr, des, thr, sys_ = paper_split
    for k in (0.5, 1.0, 3.0, 100.0):
        chi = k * thr.threshold
        sp = sys_.split(chi)
        assert sp.converged and sp.residual < 1e-13
        w = np.linalg.eigvals(error_matrix(pr, des, chi))
        both = np.concatenate([np.linalg.eigvals(sp.slow), np.linalg.eigvals(sp.fast)])
        assert both.size == w.size
        assert _matched(both, w) < 1e-9 and _matched(w, both) < 1e-9


def test_the_slow_crossing_is_the_threshold_of_w(paper_split):
    """The threshold located on the slow subsystem lies in the band where W(chi)'s own
    abscissa is undecided, and W(chi) changes stability across it."""
    pr, des, thr, _ = paper_split
    t = thr.threshold
    assert thr.threshold_located_by == "regula falsi on the slow subsystem"
    band = thr.rounding_band_relative
    assert abs(t - thr.bisected_threshold) <= 2 * band * t
    for f, sign in ((1 + 1e-6, -1), (1 - 1e-6, 1)):
        assert np.sign(np.linalg.eigvals(error_matrix(pr, des, f * t)).real.max()) == sign


@pytest.fixture(params=["full order", "by blocks"])
def verdict_path(request, monkeypatch):
    """Both ways split_verdict decides: at the full order, and by blocks as past
    CONGRUENCE_MAX_DIM (forced here by a zero limit)."""
    if request.param == "by blocks":
        monkeypatch.setattr(sv, "CONGRUENCE_MAX_DIM", 0)
    return request.param


def test_the_split_verdict_proves_both_sides_near_the_crossing(paper_split, verdict_path):
    """At 4e-6 from the crossing W(chi) is proven Hurwitz above it and unstable below it in
    the split's coordinates, on W(chi) formed from the floats (lmi.proofs.formation.w_parts),
    both at the full order and by blocks."""
    pr, des, thr, _ = paper_split
    data = coupling_parts(pr, des)
    t = thr.threshold
    for f in (1 + 4e-6, 1 - 4e-6):
        W, err = w_parts(data, f * t)
        v, why = split_verdict(W, err, pr.N, f > 1)
        assert why is None and v.holds is True, (why, v)


def test_a_split_verdict_on_the_wrong_side_is_never_true(paper_split, verdict_path):
    """Just below the crossing W(chi) is unstable: no Lyapunov proof may hold there, and
    just above it no instability proof."""
    pr, des, thr, _ = paper_split
    data = coupling_parts(pr, des)
    t = thr.threshold
    for f in (1 - 1e-4, 1 + 1e-4):
        W, err = w_parts(data, f * t)
        v, _ = split_verdict(W, err, pr.N, f < 1)
        assert v is None or v.holds is not True


def test_without_its_coupling_block_the_split_matrix_does_not_prove_it(paper_split,
                                                                        monkeypatch):
    """X_sf is what lets X~ reach the threshold: with it zero the proof at 1e-5 above the
    crossing fails."""
    import ocp.observer.slow_fast as sf
    pr, des, thr, _ = paper_split
    W, err = w_parts(coupling_parts(pr, des), (1 + 1e-5) * thr.threshold)
    monkeypatch.setattr(sf, "coupling_sylvester", lambda As, Af, R: np.zeros_like(R))
    v, why = split_verdict(W, err, pr.N, True)
    assert v is None or v.holds is not True


@pytest.mark.parametrize("two_floats", [False, True])
def test_split_similarity_bound_covers_the_exact_similar_matrix(paper_split, two_floats):
    """m K^{-1} W K and its bound against the same product in exact rational arithmetic on
    the multi-float W (a second method: fractions, no splitting), with H one float array or
    the exact sum of two."""
    from fractions import Fraction
    from lmi.proofs.split_verdict import _sum_difference_basis, split_similarity
    pr, des, thr, sys_ = paper_split
    N, m = pr.N, pr.m
    W, err = w_parts(coupling_parts(pr, des), 1.5 * thr.threshold)
    H0 = sys_.split(1.5 * thr.threshold).H
    D = np.random.default_rng(5).normal(size=H0.shape) * 1e-17 * np.abs(H0).max()
    H = (H0, D) if two_floats else H0
    Wt, Et = split_similarity(W, np.zeros_like(err), N, H)
    S, mSi = _sum_difference_basis(m)
    n = m * N
    fr = np.vectorize(Fraction, otypes=[object])
    Hx = fr(H0) + (fr(D) if two_floats else 0)
    G = fr(np.eye(n))
    G[N:, :N] = -Hx
    Gi = fr(np.eye(n))
    Gi[N:, :N] = Hx
    rows = np.random.default_rng(3).choice(n, 10, replace=False)    # some of every block row
    rows = np.union1d(rows, [0, N - 1, N, n - 1])
    left = G[rows].dot(fr(np.kron(S, np.eye(N))))     # exact rows of G (S (x) I)
    exact = left.dot(sum(fr(p) for p in W)).dot(fr(np.kron(mSi, np.eye(N)))).dot(Gi)
    got = sum(fr(p[rows]) for p in Wt)
    gap = np.vectorize(lambda a: float(abs(a)))(got - exact)
    assert np.all(gap <= Et[rows])


def _positive_thresholds(count, seed):
    """(problem, design, threshold record) of the seeded random graphs with two or more
    leaders (:func:`tests.strategies.observer_cases`) whose threshold is positive."""
    out = []
    for pr, des in observer_cases(count, seed, min_n=4, max_n=7):
        thr = stability_threshold(pr, des)
        assert thr.status == "ok" and thr.threshold is not None, thr.reason
        if thr.threshold > 0:    # W(0) Hurwitz: no crossing to test
            out.append((pr, des, thr))
    return out


@pytest.fixture(scope="module")
def positive_thresholds():
    cases = _positive_thresholds(12, seed=11)
    # most random graphs need coupling: a sample with few positive thresholds tests little
    assert len(cases) >= 6
    return cases


def test_random_graphs_threshold_on_the_slow_subsystem_is_a_crossing_of_w(positive_thresholds):
    """On seeded random connected graphs with two or more leaders, W(chi) is Hurwitz just
    above the threshold (numpy) and, where the slow subsystem located it, unstable just
    below; at least a quarter of them are located on the slow subsystem."""
    located = 0
    for pr, des, thr in positive_thresholds:
        t = thr.threshold
        d = max(1e-5, 4 * (thr.rounding_band_relative or 0.0))
        assert np.linalg.eigvals(error_matrix(pr, des, (1 + d) * t)).real.max() < 0
        if thr.threshold_located_by == "regula falsi on the slow subsystem":
            located += 1
            assert np.linalg.eigvals(error_matrix(pr, des, (1 - d) * t)).real.max() > 0
    assert 4 * located >= len(positive_thresholds)


def test_random_graphs_a_split_reading_has_the_sign_of_w(positive_thresholds):
    """Where the threshold search reads the sign of W(chi)'s abscissa off the split (its slow
    subsystem, and the fast block's logarithmic norm for a stable reading), numpy's
    eigenvalues of W(chi) itself, where decided, have the same sign; on the seeded graphs
    at least one reading in three is compared."""
    compared = total = 0
    for pr, des, thr in positive_thresholds:
        compared, total = _compare_split_readings(pr, des, thr, compared, total)
    assert 3 * compared >= total > 0


def _compare_split_readings(pr, des, thr, compared, total):
    """Assert the split's decided readings of W(chi) at multiples of the threshold have the
    sign of numpy's eigenvalues; (readings compared, readings tried) so far."""
    from ocp.rounding import eigenvalue_rounding_level
    from ocp.observer import threshold
    sa = threshold._AbscissaOracle(pr, des, None, eager=True)
    for k in (0.3, 0.9, 0.999, 1.001, 1.1, 3.0, 1e3):
        total += 1
        chi = k * thr.threshold
        reading = sa._split_reading(chi)
        if reading is None or abs(reading[0].real) <= reading[1]:
            continue
        W = error_matrix(pr, des, chi)
        a = np.linalg.eigvals(W).real.max()
        if abs(a) > eigenvalue_rounding_level(W):
            compared += 1
            assert np.sign(a) == np.sign(reading[0].real), (k, a, reading)
    return compared, total


def _fast_block(min_eig, seed):
    """A stand-in split whose fast block A_f = -D^{1/2} (I + E + S) D^{1/2}, with S skew and
    E symmetric, has -(A_f + A_f^T) = 2 D^{1/2} (I + E) D^{1/2}: by Sylvester's law of inertia
    positive definite exactly when min_eig = lambda_min(I + E) > 0. D spans 14 decades, as
    the rows of chi mu_k T_j^{-1} do."""
    rng = np.random.default_rng(seed)
    n = 120
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    ev = np.linspace(min_eig, 2.0, n)
    B = (Q * ev) @ Q.T
    S = rng.standard_normal((n, n))
    d = np.sqrt(10.0 ** rng.uniform(0, 14, n))
    Af = -(d[:, None] * (B + S - S.T) * d)
    return SimpleNamespace(fast=Af, residual_norm=0.0)


def test_the_fast_block_reading_is_decided_on_the_unit_diagonal_scale():
    """The fast block's logarithmic norm is read with the rounding level of its own scale:
    decided negative for a margin of 1e-6 on a unit diagonal across 14 decades of row scales
    (the norm-wise level of the largest row, ~1e-14 x 1e14, would hide it), and never where
    -(A_f + A_f^T) has a negative eigenvalue."""
    from ocp.observer.threshold import _fast_block_stable
    for seed in range(3):
        assert _fast_block_stable(_fast_block(1e-6, seed))
        assert not _fast_block_stable(_fast_block(-1e-6, seed))


def test_cayley_ritz_values_are_eigenvalues_of_a_known_spectrum():
    """A matrix of order 300 with a known spectrum spread as W^(chi)'s is (two unstable
    eigenvalues near the axis, the rest down to -1e8): the Cayley transform's Ritz values are
    its unstable eigenvalues, within their residuals' reach."""
    from ocp.linalg import cayley_eigenpairs
    rng = np.random.default_rng(5)
    n = 300
    lam = np.concatenate([[0.7, 0.02], -10.0 ** rng.uniform(-2, 8, n - 2)])
    V = rng.standard_normal((n, n)) + 5 * np.eye(n)
    W = V @ np.diag(lam) @ np.linalg.inv(V)
    pairs = cayley_eigenpairs(W)
    got, res = pairs.values, pairs.residuals
    assert np.all(res < 1e-6 * np.abs(lam).max())
    assert sorted(np.round(got.real, 6)) == [0.02, 0.7]
    # their conditions, from the left Ritz vectors on the same LU, against the full
    # eigenvectors': ARPACK's tolerance (1e-8) over the gap of the transform's values near
    # -1 (about 0.06 here) leaves each vector accurate to about 1e-6
    import scipy.linalg as sla
    w, vl, vr = sla.eig(W, left=True, right=True)
    for value, kappa in zip(got, pairs.conditions()):
        j = int(np.argmin(np.abs(w - value)))
        exact = 1.0 / abs(vl[:, j].conj() @ vr[:, j]) * (
            np.linalg.norm(vl[:, j]) * np.linalg.norm(vr[:, j]))
        assert kappa == pytest.approx(exact, rel=1e-4)


def test_random_graphs_krylov_readings_give_the_dense_threshold(positive_thresholds,
                                                                  monkeypatch):
    """With the Cayley transform's Ritz values reading every unstable chi (its order floor
    lowered to 0), the threshold is the one of the dense eigenvalue problems, within the
    crossing's resolution."""
    from ocp.observer import threshold
    monkeypatch.setattr(threshold, "KRYLOV_MIN_DIM", 0)
    saved = 0
    for pr, des, thr in positive_thresholds:
        got = stability_threshold(pr, des)
        assert got.status == "ok"
        tol = max(1e-5, 4 * (thr.rounding_band_relative or 0.0))
        assert got.threshold == pytest.approx(thr.threshold, rel=tol)
        saved += thr.eigenvalue_problems - got.eigenvalue_problems
    assert saved > 0     # the dense problems the Ritz values stood in for


def test_the_coupling_sylvester_is_accepted_on_its_backward_error():
    """A_s^T X + X A_f + R = 0 with A_f's eigenvalues across 11 decades (the fast block of
    a large chi): X is accepted, though its residual relative to ||R|| alone stays above
    the fixed point's tolerance. It agrees with scipy's Bartels-Stewart solution within
    both residuals over sep(A_s^T, A_f), the least singular value of the Kronecker form."""
    import scipy.linalg as sla
    from ocp.observer.slow_fast import coupling_sylvester
    rng = np.random.default_rng(11)
    n, k = 12, 60
    As = -np.diag(rng.uniform(0.01, 4.0, n)) + 0.1 * rng.standard_normal((n, n))
    Q, _ = np.linalg.qr(rng.standard_normal((k, k)))
    Af = Q @ np.diag(-np.logspace(2, 13, k)) @ Q.T + 10.0 * rng.standard_normal((k, k))
    R = 1e5 * rng.standard_normal((n, k))
    X = coupling_sylvester(As, Af, R)
    ref = sla.solve_sylvester(As.T, Af, -R)

    def residual(Y):
        return np.linalg.norm(As.T @ Y + Y @ Af + R)
    assert residual(X) / np.linalg.norm(R) > 1e3 * 64 * np.finfo(float).eps
    sep = np.linalg.svd(np.kron(np.eye(k), As.T) + np.kron(Af.T, np.eye(n)),
                        compute_uv=False)[-1]
    assert np.linalg.norm(X - ref) <= 1.01 * (residual(X) + residual(ref)) / sep
