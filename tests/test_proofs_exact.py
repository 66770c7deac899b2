"""The proofs of lmi.proofs against exact rational arithmetic (python-flint, tests/exact.py).

Every verdict that says True or False is checked against the exact answer for the floats
given: none may be wrong (an undecided verdict is allowed). The cases are seeded and come
in kinds: random ones at the boundary of definiteness, the same scaled from 2^-1070 to
2^1000 (gradual underflow, and the error-free products' overflow), skew cancellation, a
nearly singular X, definiteness and inertia verdicts, and signed or NaN error bounds.
"""

import numpy as np
import pytest

from lmi.proofs.definite import definite_verdict
from lmi.proofs.verify import inertia_verdict, lyapunov_verdict
from ocp.errors import InputError

from .exact import inertia_holds, lyapunov_holds, positive_definite, rational, rational_matrix

#: (exponent of W, exponent of X) of the scaled kind: W X's products from 2^-1070 to 2^1000
SCALES = ((0, 0), (-510, -510), (-530, -545), (-1000, -20), (-1070, 1000), (500, 480),
          (990, -10), (-400, 1000))


def _spd(rng, n):
    G = rng.normal(size=(n, n))
    return G @ G.T + 0.1 * np.eye(n)


def _at_the_boundary(rng, W, X):
    """An offset -t I at which W^T X + X W + t I is singular up to a relative 1e-16..1e-6,
    on either side, so that only a careful test decides its sign."""
    S = W.T @ X + X @ W
    lam = float(np.linalg.eigvalsh(-S)[0])
    return -lam * (1 + rng.choice([-1, 1]) * 10.0 ** rng.uniform(-16, -6)) * np.eye(W.shape[0])


def _lyapunov_cases(kind, rng, count):
    for _ in range(count):
        n = int(rng.integers(2, 5))
        if kind == "boundary":
            W, X = rng.normal(size=(n, n)), _spd(rng, n)
        elif kind == "scaled":
            a, b = SCALES[int(rng.integers(len(SCALES)))]
            W = np.ldexp(rng.normal(size=(n, n)), a)
            X = np.ldexp(_spd(rng, n), b)
        elif kind == "cancellation":
            K = rng.normal(size=(n, n)) * 1e8
            W = (K - K.T) - 1e-3 * np.eye(n)
            X = np.diag(1 + 1e-9 * rng.random(n))
        else:   # nearly singular X
            v = rng.normal(size=(n, 1))
            X = v @ v.T + 10.0 ** rng.uniform(-15, -9) * np.eye(n)
            X = (X + X.T) / 2
            W = -np.eye(n) + 0.1 * rng.normal(size=(n, n))
        X = (X + X.T) / 2
        if not (np.all(np.isfinite(W.T @ X)) and np.all(np.isfinite(X))):
            continue
        C = _at_the_boundary(rng, W, X)
        if not np.all(np.isfinite(C)):
            continue
        yield W, X, C


@pytest.mark.parametrize("kind, seed, count", [("boundary", 1, 60), ("scaled", 2, 120),
                                               ("cancellation", 3, 40), ("near-singular X", 4, 40)])
def test_no_lyapunov_verdict_is_unsound(kind, seed, count):
    """lyapunov_verdict(W, X, C) decides X > 0 and W^T X + X W - C < 0 only as exact
    arithmetic does, and decides a share of the cases (a test that decides none proves
    nothing)."""
    rng = np.random.default_rng(seed)
    decided = tried = 0
    for W, X, C in _lyapunov_cases(kind, rng, count):
        tried += 1
        v = lyapunov_verdict(W, X, C)
        if v.holds is None:
            continue
        decided += 1
        assert v.holds == lyapunov_holds(W, X, C), (kind, W, X, C, v)
    assert tried >= count // 2 and decided >= tried // 4, (tried, decided)


def test_no_definiteness_verdict_is_unsound():
    """definite_verdict on symmetric matrices whose least eigenvalue sits at 1e-16..1e-6 of
    their norm, on either side of zero, scaled from 2^-1070 to 2^1000."""
    rng = np.random.default_rng(5)
    decided = 0
    for k in range(150):
        n = int(rng.integers(2, 6))
        Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
        lam = np.concatenate([[rng.choice([-1, 1]) * 10.0 ** rng.uniform(-16, -6)],
                              rng.uniform(0.5, 2.0, n - 1)])
        A = Q @ np.diag(lam) @ Q.T
        A = np.ldexp((A + A.T) / 2, int(rng.choice([-1070, -1030, -600, 0, 600, 1000])))
        if not np.all(np.isfinite(A)) or not np.any(A):
            continue
        v = definite_verdict(A)
        if v.holds is not None:
            decided += 1
            assert v.holds == positive_definite(rational_matrix(A)), (k, A, v)
    assert decided >= 40


def test_no_inertia_verdict_is_unsound():
    """inertia_verdict(W, X) proves an eigenvalue of W in the right half-plane only where
    W^T X + X W < 0 and X is not positive semidefinite, exactly; on scaled W and X too."""
    import scipy.linalg as sla
    rng = np.random.default_rng(6)
    decided = 0
    for k in range(60):
        n = int(rng.integers(2, 5))
        W = rng.normal(size=(n, n)) - 0.5 * np.eye(n)
        if np.linalg.eigvals(W).real.max() <= 1e-3:
            W = W + np.eye(n) * (1e-3 - np.linalg.eigvals(W).real.max() + 0.2)
        X = sla.solve_continuous_lyapunov(W.T, -np.eye(n))
        X = (X + X.T) / 2
        a, b = SCALES[k % len(SCALES)]
        W, X = np.ldexp(W, a), np.ldexp(X, b)
        if not (np.all(np.isfinite(W.T @ X)) and np.any(X)):
            continue
        v = inertia_verdict(W, X)
        if v.holds:
            decided += 1
            assert inertia_holds(W, X), (k, W, X, v)
    assert decided >= 20


@pytest.mark.parametrize("call", [
    lambda: lyapunov_verdict(np.eye(2), np.eye(2), offset_error=-10.0),
    lambda: lyapunov_verdict(np.eye(2), np.eye(2), offset_error=float("nan")),
    lambda: lyapunov_verdict(-np.eye(2), np.eye(2), W_error=-np.ones((2, 2))),
    lambda: definite_verdict(-np.eye(2), formation_error=-10.0),
    lambda: definite_verdict(np.eye(2), formation_error=float("nan")),
    lambda: definite_verdict(np.zeros((0, 0))),
])
def test_a_signed_or_nan_bound_or_an_empty_matrix_is_an_input_error(call):
    with pytest.raises(InputError):
        call()


def test_the_counterexample_of_gradual_underflow_is_not_proven():
    """W and X near 2^-510, so that their products fall below 2^-1022: the verdict on the
    inequality at the offset where it fails by a relative 1e-12 is never True."""
    rng = np.random.default_rng(7)
    for _ in range(40):
        W = np.ldexp(rng.normal(size=(2, 2)), -510)
        X = np.ldexp(_spd(rng, 2), -510)
        S = W.T @ X + X @ W
        lam = float(np.linalg.eigvalsh(-S)[0])
        C = -lam * (1 + 1e-12) * np.eye(2)      # -S - t I has a negative eigenvalue
        if not np.any(C) or lyapunov_holds(W, X, C):
            continue
        assert lyapunov_verdict(W, X, C).holds is not True


def test_every_link_of_a_chain_is_proven_in_ball_arithmetic(paper):
    """Each link [a, b] of the paper's chain, its P rebuilt as the chain built it, is proven
    in ball arithmetic at 128 bits on the design's floats (python-flint arb, an independent
    path): P > 0 and P W(chi) + W(chi)^T P < 0 at both ends, for the exact W(chi)."""
    from flint import ctx

    from lmi.chains.chain import lyapunov_chain, modal_lyapunov_matrix
    from lmi.proofs.certificate import certified_closed_form_fixed_T
    from ocp.observer import coupling_direction, error_matrix, stability_threshold

    from ocp import minimal_psd_riccati
    from ocp.observer import design_observer

    from .exact import ball_positive_definite, balls, design_w_balls
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    thr = stability_threshold(pr, d).threshold
    tail = certified_closed_form_fixed_T(pr, d).chi
    r = lyapunov_chain(pr, d, 1.01 * thr, tail)
    assert r.certified and len(r.links) >= 3, r.reason
    # the chain records both ends' proofs of every link, not only the last one
    proofs = r.checks["link_proofs"]
    assert len(proofs) == 2 * len(r.links) and all(p["holds"] is True for p in proofs)
    assert [p["chi"] for p in proofs] == [x for a, _, b, _ in r.links for x in (a, b)]
    from flint import arb
    W0, M = error_matrix(pr, d, 0.0), coupling_direction(pr, d)
    old = ctx.prec
    ctx.prec = 128
    try:
        W0b, Mb = design_w_balls(pr, d)
        for a, c, b, _ in r.links:
            P = modal_lyapunov_matrix(np.linalg.eig(W0 - c * M)[1])
            P = (P + P.T) / 2
            Pb = balls(P)
            assert ball_positive_definite(Pb)
            for chi in (a, b):
                W = W0b - Mb * arb(float(chi))
                assert ball_positive_definite(-(Pb * W + W.transpose() * Pb)), (a, c, b, chi)
    finally:
        ctx.prec = old


def _ill_conditioned(seed, n, lam_min):
    """A symmetric three-term multi-float with eigenvalues from |lam_min| to 1 (the least one
    lam_min): below what double-double's congruence resolves."""
    from ocp.multifloat import mf_matmul
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    lam = np.geomspace(abs(lam_min), 1.0, n)
    lam[0] = lam_min
    parts = mf_matmul(mf_matmul(Q, np.diag(lam), 3), Q.T, 3)
    return tuple(np.triu(p) + np.triu(p, 1).T for p in parts)


@pytest.mark.parametrize("seed", range(4))
def test_the_ball_stage_is_right_where_double_double_cannot_decide(seed):
    """Eigenvalues 1e-20 apart from 1 (or one at -1e-20): the ball-arithmetic stage decides
    (a proof, or a witness vector from its inverse iteration), and its verdict is the exact
    one."""
    from ocp.multifloat import mf_to_float
    for lam_min in (1e-20, -1e-20):
        parts = _ill_conditioned(seed, 24, lam_min)
        A = mf_to_float(parts)
        A = np.triu(A) + np.triu(A, 1).T
        v = definite_verdict(A, parts=parts)
        truth = positive_definite(rational_matrix(parts))
        assert v.holds is None or v.holds == truth
        if lam_min > 0:
            assert truth and v.holds is True and v.precision.startswith("arb-")
            assert 0 < v.margin < 1.01e-20
        else:      # disproven by a vector, whichever stage found it
            assert not truth and v.holds is False and v.margin < 0


@pytest.mark.parametrize("seed", range(30))
def test_ball_cholesky_agrees_with_exact_rationals(seed):
    """Symmetric matrices at the boundary of definiteness (lambda_min 1e-16..1e-6 of the
    norm, on either side): a pivot proven positive or negative is the exact answer."""
    import flint
    from lmi.proofs.definite import ball_cholesky
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    G = rng.normal(size=(n, n))
    S = G @ G.T
    lam = float(np.linalg.eigvalsh(S)[0])
    A = S - lam * (1 + rng.choice([-1, 1]) * 10.0 ** rng.uniform(-16, -6)) * np.eye(n)
    A = np.triu(A) + np.triu(A, 1).T
    with flint.ctx.workprec(512):
        verdict, _ = ball_cholesky(flint.arb_mat([[flint.arb(float(x)) for x in r] for r in A]),
                                   block=2)
    if verdict != "undecided":
        assert (verdict == "positive") == positive_definite(rational_matrix(A))


def _block_dominant(rng, n, N, boundary):
    """A symmetric X whose trailing block of order n - N is ~1e12 and well conditioned, and
    whose Schur complement has its least eigenvalue at 1e-16..1e-6 on either side of zero
    (``boundary``), or at 1e-3 above it."""
    F = _spd(rng, n - N) * 1e12
    B = rng.normal(size=(N, n - N)) * 1e6
    Q = np.linalg.qr(rng.normal(size=(N, N)))[0]
    small = (rng.choice([-1, 1]) * 10.0 ** rng.uniform(-16, -6)) if boundary else 1e-3
    lam = np.concatenate([[small], rng.uniform(0.5, 2.0, N - 1)])
    A = Q @ np.diag(lam) @ Q.T + B @ np.linalg.solve(F, B.T)
    X = np.block([[A, B], [B.T, F]])
    return (X + X.T) / 2


def test_no_split_definiteness_verdict_is_unsound():
    """split_definite decides X > 0 only as exact arithmetic does, on dense matrices at the
    boundary of definiteness and on block-dominant ones whose Schur complement is."""
    from lmi.proofs.by_blocks import split_definite
    rng = np.random.default_rng(7)
    decided = 0
    for k in range(90):
        n = int(rng.integers(3, 6))
        N = int(rng.integers(1, n))
        if k % 3 == 0:
            Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
            lam = np.concatenate([[rng.choice([-1, 1]) * 10.0 ** rng.uniform(-16, -6)],
                                  rng.uniform(0.5, 2.0, n - 1)])
            X = Q @ np.diag(lam) @ Q.T
            X = (X + X.T) / 2
        else:
            X = _block_dominant(rng, n, N, boundary=k % 3 == 1)
        v = split_definite(X, N)
        if v.holds is not None:
            decided += 1
            assert v.holds == positive_definite(rational_matrix(X)), (k, X, v)
    assert decided >= 30


def test_no_split_lyapunov_or_inertia_verdict_is_unsound():
    """split_lyapunov_verdict and split_inertia_verdict on slow-fast block-triangular W (its
    fast block ~1e8 times faster) with the Lyapunov matrix of split_lyapunov, stable or with
    one unstable slow eigenvalue, W perturbed entrywise: every True is exact."""
    from lmi.proofs.split_verdict import split_inertia_verdict, split_lyapunov_verdict
    from ocp.observer.slow_fast import split_lyapunov
    rng = np.random.default_rng(8)
    proven = {True: 0, False: 0}
    for k in range(40):
        N, m = int(rng.integers(1, 3)), int(rng.integers(2, 4))
        stable = k % 2 == 0
        As = rng.normal(size=(N, N)) - 2.0 * np.eye(N)
        As = As - (np.linalg.eigvals(As).real.max() + (1e-3 if stable else -1e-2)) * np.eye(N)
        Af = -1e8 * (np.eye((m - 1) * N) + 0.1 * rng.normal(size=((m - 1) * N,) * 2))
        Acr = rng.normal(size=(N, (m - 1) * N))
        Xt = split_lyapunov(As, Af, Acr, m)[0]
        if Xt is None:
            continue
        Xt = (Xt + Xt.T) / 2
        W = np.block([[As, Acr], [rng.normal(size=(Af.shape[0], N)) * 1e-9, Af]])
        if stable:
            v = split_lyapunov_verdict((W,), np.zeros_like(W), Xt, N)
            if v.holds is not None:
                assert v.holds == lyapunov_holds(W, Xt), (k, v)
        else:
            v = split_inertia_verdict((W,), np.zeros_like(W), Xt, N)
            if v.holds:
                assert inertia_holds(W, Xt), (k, v)
            # and no stability proof of an unstable W
            assert split_lyapunov_verdict((W,), np.zeros_like(W), Xt, N).holds is not True
        proven[stable] += v.holds is True
    assert proven[True] >= 10 and proven[False] >= 10, proven


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_an_offset_given_as_an_exact_sum_is_decided_past_its_rounding(sign):
    """C = [[1, 1], [1, 1]] + sign 2^-60 I (W = 0, X = I): its rounding to double is singular,
    so only the exact sum decides. As a tuple the positive one is proven and the negative
    one is not; as its rounding neither is. Exact rationals confirm the answers."""
    hi = np.ones((2, 2))
    lo = sign * 2.0 ** -60 * np.eye(2)
    W, X = np.zeros((2, 2)), np.eye(2)
    exact = positive_definite(rational_matrix(hi) + rational_matrix(lo))
    assert exact is (sign > 0)
    v = lyapunov_verdict(W, X, offset=(hi, lo))
    assert (v.holds is True) is exact
    assert lyapunov_verdict(W, X, offset=hi + lo).holds is not True


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_inverse_bound_covers_the_exact_inverse_entry_by_entry(seed):
    """inverse_dd's entrywise bound against T^{-1} of the float T in exact rationals, for
    symmetric T of condition 1e4 to 1e12 (the fixed-T designs' range); and it is no looser
    than the 2-norm bound ||R||_F ||I - R T||_F (its floor included) put in every entry."""
    from lmi.proofs.formation import inverse_dd
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 7))
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    T = (Q * np.logspace(0, 4 * seed, n)) @ Q.T
    T = (T + T.T) / 2
    R, D = inverse_dd(T)
    exact = rational_matrix(T).inv()
    got = rational_matrix(R)
    residual = rational_matrix(np.eye(n)) - got * rational_matrix(T)
    for i in range(n):
        for j in range(n):
            assert abs(exact[i, j] - got[i, j]) <= rational(D[i, j])
    e2 = np.sqrt(sum(float(residual[i, j]) ** 2 for i in range(n) for j in range(n)))
    floor = 2.0 ** -130 * n * n * np.abs(R[0]).max() * np.abs(T).max()
    assert D.max() <= np.linalg.norm(R[0], "fro") * (e2 + floor)


@pytest.mark.parametrize("seed", [4, 5])
def test_the_kronecker_trailing_product_lies_within_its_bound(seed):
    """X W for X = [[X_s, X_sf], [X_sf^T, I (x) (A - B) + 1 1^T (x) B]] (the split's Lyapunov
    matrix as rounded) and a three-term W spanning many magnitudes, by the structured
    product, against exact rationals: every entry within its bound, and the structure
    detected."""
    from lmi.proofs.by_blocks import kron_trailing
    from lmi.proofs.verify import mf_xw
    from ocp.multifloat import multifloat
    rng = np.random.default_rng(seed)
    N, q = 2, 3
    n = N * (q + 1)
    Z = _spd(rng, N)
    A, B = 1e6 * (1 - 1 / (q + 1)) * Z, 1e6 * (-1 / (q + 1)) * Z
    X = rng.normal(size=(n, n))
    X = X + X.T
    for i in range(q):
        for j in range(q):
            X[N + i * N:N + (i + 1) * N, N + j * N:N + (j + 1) * N] = A if i == j else B
    assert kron_trailing(X, N) is not None
    W = multifloat(tuple(rng.normal(size=(n, n)) * 10.0 ** rng.integers(-3, 9, size=(n, n))
                         * 2.0 ** (-53 * k) for k in range(3)), 3, renormalise=True)
    P, bound = mf_xw((X,), W, N)
    exact = rational_matrix(X) * rational_matrix(W)
    got = rational_matrix(P)
    for i in range(n):
        for j in range(n):
            assert abs(exact[i, j] - got[i, j]) <= rational(bound[i, j])
    assert bound.max() < 2.0 ** -100 * np.abs(P[0]).max()
    X[N, -1] = X[-1, N] = X[N, -1] * (1 + 2.0 ** -52)      # one off-diagonal block differs
    assert kron_trailing(X, N) is None


def test_no_split_definiteness_verdict_on_a_kronecker_fast_block_is_unsound(monkeypatch):
    """X = [[X_s, X_sf], [X_sf^T, I (x) (A - B) + 1 1^T (x) B]] decided through F's two
    blocks: at the boundary of definiteness in its Schur complement, in F's block
    A + (q - 1) B, or in A - B, every True or False is exact, and the structure is used."""
    from lmi.proofs import by_blocks
    used = []
    kron = by_blocks._kron_definite
    monkeypatch.setattr(by_blocks, "_kron_definite",
                        lambda *a, **k: used.append(1) or kron(*a, **k))
    rng = np.random.default_rng(9)
    decided = 0
    for k in range(45):
        N, q = int(rng.integers(1, 3)), int(rng.integers(2, 4))
        Z = _spd(rng, N)
        Y = _spd(rng, N)
        tiny = rng.choice([-1, 1]) * 10.0 ** rng.uniform(-15, -8)
        if k % 3 == 0:       # A - B at the boundary
            D = Z - (np.linalg.eigvalsh(Z)[0] + tiny) * np.eye(N)
            E = Y
        elif k % 3 == 1:     # A + (q - 1) B at the boundary
            D, E = Z, Y - (np.linalg.eigvalsh(Y)[0] + tiny) * np.eye(N)
        else:
            D, E = Z, Y
        B = (E - D) / q
        A = D + B
        A, B = (A + A.T) / 2, (B + B.T) / 2
        n = N * (q + 1)
        X = np.zeros((n, n))
        for i in range(q):
            for j in range(q):
                X[N + i * N:N + (i + 1) * N, N + j * N:N + (j + 1) * N] = A if i == j else B
        C = rng.normal(size=(N, n - N))
        Xs = C @ np.linalg.solve(X[N:, N:] + 1e-3 * np.eye(n - N), C.T)
        if k % 3 == 2:       # the Schur complement at the boundary
            S0 = _spd(rng, N)
            Xs = Xs + S0 - (np.linalg.eigvalsh(S0)[0] + tiny) * np.eye(N)
        else:
            Xs = Xs + _spd(rng, N)
        X[:N, :N] = (Xs + Xs.T) / 2
        X[:N, N:], X[N:, :N] = C, C.T
        v = by_blocks.split_definite(X, N, fast_block=N)
        if v.holds is not None:
            decided += 1
            assert v.holds == positive_definite(rational_matrix(X)), (k, v)
    assert len(used) == 45
    assert decided >= 15
