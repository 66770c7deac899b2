"""Chains of links in the slow-fast split's coordinates (lmi.chains.split_chain) against eigenvalues,
dense products and the bracket's own formation of W(chi)."""

import dataclasses

import numpy as np
import pytest

from lmi.proofs.formation import coupling_parts, w_parts
from lmi.chains.split_chain import (_at, _ExactParts, _g_similarity_double, _split_in_double,
                             _sum_difference_double, _weighted, fast_weight, split_chain,
                             split_link_matrix)
from lmi.proofs import definite
from lmi.proofs.by_blocks import split_definite
from lmi.proofs.split_verdict import (g_similarity, _sum_difference_basis,
                                      split_inertia_verdict, split_lyapunov_verdict,
                                      sum_difference_similarity)
from lmi.proofs.verify import lyapunov_verdict
from ocp import minimal_psd_riccati
from ocp.multifloat import mf_to_float
from ocp.observer.slow_fast import split_lyapunov
from ocp.observer import coupling_direction, design_observer, error_matrix, stability_threshold

from .exact import positive_definite, rational_matrix


@pytest.fixture(scope="module")
def paper_design(paper):
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    return pr, d, stability_threshold(pr, d).threshold


def _abscissa(pr, d, chi):
    return float(np.linalg.eigvals(error_matrix(pr, d, chi)).real.max())


def test_split_chain_certifies_the_paper_T_and_eigenvalues_agree(paper_design):
    """Down from 2 x the threshold to 1.01 x: the links overlap, the top one reaches the tail,
    and W(chi)'s eigenvalues (accurate on the 3 x 3 grid) are in the left half-plane on a
    dense grid of what they certify."""
    pr, d, thr = paper_design
    r = split_chain(pr, d, 2 * thr, 1.01 * thr, )
    assert r.certified and r.chi == pytest.approx(1.01 * thr, rel=1e-15), r.reason
    assert r.links[0][2] >= 2 * thr
    for (a_hi, _, _, _), (_, _, b_lo, kind) in zip(r.links, r.links[1:]):
        assert b_lo >= a_hi and kind == "split"
    assert r.proof[0].holds is True and r.checks["links"] == len(r.links)
    grid = np.geomspace(r.chi, 2 * thr, 200)
    assert max(_abscissa(pr, d, c) for c in grid) < 0


def test_split_chain_stops_above_the_threshold(paper_design):
    """With its floor below the threshold the chain certifies nothing where W(chi) is proven
    unstable: its lowest end lies above the lower end of the proven bracket (an
    Ostrowski-Schneider proof of an eigenvalue in the right half-plane, lmi.chains.bracket), and at
    a hundredth of the threshold above it the eigenvalues agree that W(chi) is Hurwitz."""
    from lmi.chains.bracket import proven_threshold_bracket
    pr, d, thr = paper_design
    br = proven_threshold_bracket(pr, d, thr)
    assert br["proven"]
    r = split_chain(pr, d, 1.05 * thr, 0.9 * thr, )
    assert r.certified and br["bracket"][0] < r.chi < 1.05 * thr
    assert _abscissa(pr, d, r.chi + 0.01 * thr) < 0


def test_a_link_end_beyond_its_pencil_interval_is_not_proven(paper_design):
    """Above the interval the pencil gives in double, the link's inequality fails: the
    verdict must not say it holds there, while it does at the shrunk ends."""
    pr, d, thr = paper_design
    N = pr.N
    Wp0 = _sum_difference_double(error_matrix(pr, d, 0.0), N)
    Mp = _sum_difference_double(coupling_direction(pr, d), N)
    c = 1.2 * thr
    H, Xt, (lo, hi) = split_link_matrix(Wp0, Mp, N, c)
    parts = _ExactParts(coupling_parts(pr, d), N).in_link(H)
    for chi, holds in ((c + 0.9 * (hi - c), True), (c - 0.9 * (c - lo), True),
                       (hi + 0.5 * (hi - c), False)):
        W, bound = _at(parts, chi)
        v = lyapunov_verdict(W, Xt, W_error=bound)
        assert (v.holds is True) is holds, (chi / thr, v)


def test_structured_products_are_the_dense_ones():
    rng = np.random.default_rng(7)
    m, N = 5, 3
    n = m * N
    A = rng.standard_normal((n, n))
    S, mSi = _sum_difference_basis(m)
    dense = np.kron(S, np.eye(N)) @ A @ np.kron(mSi, np.eye(N))
    assert np.allclose(_sum_difference_double(A, N), dense, rtol=0, atol=1e-13)
    H = rng.standard_normal((n - N, N))
    G, Gi = np.eye(n), np.eye(n)
    G[N:, :N], Gi[N:, :N] = -H, H
    assert np.allclose(_g_similarity_double(A, H, N), G @ A @ Gi, rtol=0, atol=1e-12)
    Xs, Xsf, beta = rng.standard_normal((N, N)), rng.standard_normal((N, n - N)), 2.5
    Xt = np.block([[Xs, Xsf], [Xsf.T, beta * np.kron(np.eye(m - 1) - 1.0 / m, np.eye(N))]])
    assert np.allclose(_weighted(Xs, Xsf, beta, np.eye(N), A), Xt @ A, rtol=0, atol=1e-12)
    Z = fast_weight(rng.standard_normal((N, N)) + 3 * np.eye(N), 0.1)
    Xt[N:, N:] = beta * np.kron(np.eye(m - 1) - 1.0 / m, Z)
    assert np.allclose(_weighted(Xs, Xsf, beta, Z, A), Xt @ A, rtol=0, atol=1e-12)


def test_w_at_chi_is_the_bracket_formation_within_both_bounds(paper_design):
    """W~(chi) as W_0~ + chi C~ and as the bracket forms it at chi (w_parts, then the two
    similarities): the same matrix, within the sum of their bounds. W_0 is taken as exact
    here (its rounding bound zeroed), so that the bounds compared are the formations'."""
    pr, d, thr = paper_design
    N = pr.N
    data = coupling_parts(pr, d)
    data = data._replace(W0_parts=(data.W0,) + (np.zeros_like(data.W0),) * 2,
                         W0_error=np.zeros_like(data.W0))
    Wp0 = _sum_difference_double(error_matrix(pr, d, 0.0), N)
    Mp = _sum_difference_double(coupling_direction(pr, d), N)
    H, _, _ = split_link_matrix(Wp0, Mp, N, 1.3 * thr)
    parts = _ExactParts(data, N).in_link(H)
    chi = 1.3 * thr * (1 + 2.0 ** -30)
    W1, E1 = _at(parts, chi)
    W, E = w_parts(data, chi)
    W2, E2 = g_similarity(*sum_difference_similarity(W, E, N), N, H)
    diff = np.abs((mf_to_float(W1) - mf_to_float(W2)))
    # each side's sum rounded to double is within u |W| of its exact sum
    tol = E1 + E2 + 2.0 ** -52 * (np.abs(mf_to_float(W1)) + np.abs(mf_to_float(W2)))
    assert (diff <= tol).all() and E1.max() < 1e-20 * np.abs(W1[0]).max()


def test_w_in_double_lies_within_its_bound_of_the_multi_float_formation(paper_design):
    """W~(chi) in the split's coordinates rounded to double with its bound, against the
    three-term multi-float formation of the same matrix (within 2^-130 of its parts): the
    exact matrix lies within both bounds of each, and the double bound is not vacuous."""
    pr, d, thr = paper_design
    N = pr.N
    exact = _ExactParts(coupling_parts(pr, d), N)
    Wp0 = _sum_difference_double(error_matrix(pr, d, 0.0), N)
    Mp = _sum_difference_double(coupling_direction(pr, d), N)
    for f in (1.05, 1.3, 3.0):
        H, _, _ = split_link_matrix(Wp0, Mp, N, f * thr)
        chi = f * thr * (1 + 2.0 ** -20)
        B, E = _split_in_double(exact, H, chi)
        Wm, Em = _at(exact.in_link(H), chi)
        # the multi-float side summed exactly enough: its terms fall by 2^-53 each
        diff = np.abs(((B - Wm[0]) - Wm[1]) - Wm[2])
        assert (diff <= E + Em + 2.0 ** -100 * np.abs(Wm[0])).all()
        assert E.max() < 1e-10 * np.abs(B).max()


def test_a_chain_down_stops_as_the_same_chain_up_in_the_reciprocals():
    """The creep rule of a chain built downward from its tail decides as the upward rule of
    lmi.chains.chain on 1 / chi (the same ratios), and a chain whose first link's interval puts the
    floor out of reach of its budget is not begun."""
    from lmi.chains.chain import too_slow
    rng = np.random.default_rng(20261219)
    for _ in range(200):
        floor = rng.uniform(1.0, 10.0)
        covered = floor * np.exp(rng.uniform(1e-6, 3.0))
        before = covered * np.exp(rng.uniform(1e-7, 0.5))
        left, per, t = int(rng.integers(1, 60)), rng.uniform(0.1, 20), rng.uniform(1, 100)
        down, _ = too_slow(before, covered, floor, left, per, t, None, downward=True)
        up, _ = too_slow(1 / before, 1 / covered, 1 / floor, left, per, t, None)
        assert (down is None) == (up is None)
        assert down is None or "floor" in down


def test_a_split_chain_out_of_reach_of_its_budget_is_not_begun(paper_design):
    pr, d, thr = paper_design
    r = split_chain(pr, d, 3.0 * thr, 1.01 * thr, time_budget=5.0, link_seconds=1e6)
    assert not r.certified and not r.links and "not begun" in r.reason
    assert r.checks["wall_clock"]       # the user's limit is why, and the record says so
    # and one whose floor lies more links away than it may build, whatever the time
    r = split_chain(pr, d, 1e3 * thr, 1.01 * thr, max_links=2)
    assert not r.links and "split_chain_links" in r.reason


def test_for_T_identity_the_fast_weights_factor_is_sought_and_widens_the_links(
        paper_design, monkeypatch):
    """For T = I the coupling's Sylvester residual binds, not the fast manifold's mismatch:
    the factor search takes beta far above BETA_FACTOR, the chain needs fewer links than at
    BETA_FACTOR alone, and W(chi)'s eigenvalues (accurate on the 3 x 3 grid) agree on a dense
    grid of what it certifies."""
    import lmi.chains.split_chain as sc
    from lmi.ladder.consensus_lyapunov import identity_codesign
    from ocp.observer import effective_gain
    pr, d, thr = paper_design
    T_I = [np.eye(pr.N)] * pr.m
    top = identity_codesign(pr, d, effective_gain(thr, [d.T]))
    assert top.certified
    own = stability_threshold(pr, d, T_I, ceiling=top.chi, scan="down").threshold
    r = split_chain(pr, d, top.chi, 1.01 * own, T_I, )
    assert r.certified and r.chi == pytest.approx(1.01 * own, rel=1e-15), r.reason
    assert r.checks["beta_factor"] > 10 * sc.BETA_FACTOR
    grid = np.geomspace(r.chi, top.chi, 200)
    assert max(np.linalg.eigvals(error_matrix(pr, d, c, T_I)).real.max() for c in grid) < 0
    monkeypatch.setattr(sc, "BETA_FACTORS", (sc.BETA_FACTOR,))
    fixed = split_chain(pr, d, top.chi, 1.01 * own, T_I, )
    assert len(fixed.links) > len(r.links) or not fixed.certified


def test_the_split_verdicts_agree_with_a_block_triangular_spectrum():
    """W = [[A_s, A_cr], [0, A_f]], exactly block triangular, so Hurwitz iff both diagonal
    blocks are (eigenvalues checked directly): a slow block at rate ~1e-6 and a fast one at
    ~1e12, and the split Lyapunov matrix across 17 decades. Stable, the block verdict proves
    it; shifted to an unstable slow block, it proves instability and never stability."""
    rng = np.random.default_rng(11)
    N, m = 4, 6
    nf = (m - 1) * N
    Af = -1e12 * (np.eye(nf) + 0.2 * rng.normal(size=(nf, nf)) / np.sqrt(nf))
    Acr = rng.normal(size=(N, nf)) * 1e3
    base = rng.normal(size=(N, N)) * 1e-6
    assert np.linalg.eigvals(Af).real.max() < 0
    for shift, stable in ((-1e-6, True), (+1e-6, False)):
        As = base - (np.linalg.eigvals(base).real.max() - shift) * np.eye(N)
        assert (np.linalg.eigvals(As).real.max() < 0) == stable
        Xt = split_lyapunov(As, Af, Acr, m)[0]
        Xt = (Xt + Xt.T) / 2
        W = np.block([[As, Acr], [np.zeros((nf, N)), Af]])
        zero = np.zeros_like(W)
        if stable:
            v = split_lyapunov_verdict((W,), zero, Xt, N)
            assert v.holds is True and v.margin > 0
        else:
            assert split_inertia_verdict((W,), zero, Xt, N).holds is True
            assert split_lyapunov_verdict((W,), zero, Xt, N).holds is not True


def test_split_definite_decides_at_the_leading_order_what_the_full_order_cannot(monkeypatch):
    """X = [[A, B], [B^T, F]] with F = 2^40 diag(1, 2, ...), B of entries 0, +-2^20, and
    Schur complement C = [[1, 1, 0], [1, 1 +- 2^-48, 0], [0, 0, 1]], all exact in double:
    X's least eigenvalue is about +-2^-49 of a matrix of norm 2^41. With the multi-float
    and ball stages limited to orders between N and n (as the full order of the larger grids
    exceeds them), X's own verdict cannot prove the positive one; by blocks, C is decided at
    order N. Exact rationals confirm both answers."""
    monkeypatch.setattr(definite, "CONGRUENCE_MAX_DIM", 8)
    monkeypatch.setattr(definite, "BALL_MAX_DIM", 8)
    rng = np.random.default_rng(12)
    N, n = 3, 12
    F = np.diag(2.0 ** 40 * rng.integers(1, 3, n - N).astype(float))
    B = rng.integers(-1, 2, (N, n - N)).astype(float) * 2.0 ** 20
    for sign in (1.0, -1.0):
        C = np.array([[1.0, 1.0, 0.0], [1.0, 1.0 + sign * 2.0 ** -48, 0.0], [0.0, 0.0, 1.0]])
        A = C + B @ np.linalg.solve(F, B.T)          # exact: halves and integers
        assert np.array_equal(A - B @ np.linalg.solve(F, B.T), C)
        X = np.block([[A, B], [B.T, F]])
        assert np.array_equal(X, X.T)
        exact = positive_definite(rational_matrix(X))
        assert exact is (sign > 0)
        if exact:    # a negative one has a witness at any order
            assert definite.definite_verdict(X).holds is None
        v = split_definite(X, N)
        assert v.holds is exact
        if exact:
            assert 0 < v.margin


def test_links_decided_by_blocks_certify_the_chain_and_stop_above_the_threshold(paper_design,
                                                                               monkeypatch):
    """With the full order's stages kept from proving anything (as past their order on the
    larger grids), each link is decided by blocks, the slow block leading: the chain down to
    1.01 x certifies what the eigenvalues confirm, and one with its floor below the
    threshold stops above it."""
    from lmi.chains import split_chain as sc
    from lmi.proofs import verify
    pr, d, thr = paper_design
    full_order = verify.scaled_stage
    monkeypatch.setattr(verify, "CONGRUENCE_MAX_DIM", 0)
    monkeypatch.setattr(sc, "CONGRUENCE_MAX_DIM", 0)
    monkeypatch.setattr(verify, "scaled_stage",
                        lambda *a, **k: dataclasses.replace(full_order(*a, **k), margin=None))
    calls = {"double": 0, "multi-float": 0}

    def counted(name, f):
        def g(*a, **k):
            calls[name] += 1
            return f(*a, **k)
        return g
    monkeypatch.setattr(sc, "_double_verdicts", counted("double", sc._double_verdicts))
    monkeypatch.setattr(sc, "_verdicts", counted("multi-float", sc._verdicts))
    r = split_chain(pr, d, 2 * thr, 1.01 * thr)
    assert r.certified, r.reason
    assert r.proof[0].holds is True and "by blocks" in r.proof[0].detail
    # the routes in double fail at the first link, so no later link tries them
    assert r.checks["links"] >= 2
    assert calls == {"double": 2, "multi-float": r.checks["links"]}
    grid = np.geomspace(r.chi, 2 * thr, 100)
    assert max(_abscissa(pr, d, c) for c in grid) < 0
    below = split_chain(pr, d, 1.05 * thr, 0.9 * thr)
    assert below.chi is None or _abscissa(pr, d, below.chi) < 0
