"""W^(chi) as a Kronecker part plus a low-rank part: the parts rebuild the dense matrix of
eq. (26), and the structured solves are those of a dense LU, on seeded random connected
graphs and on the bundled grids."""

import numpy as np
import pytest

from ocp.linalg import cayley_eigenpairs
from ocp.observer import error_matrix
from ocp.observer.structure import ErrorMatrixStructure
from scenarios import load_scenario

from .problems import design_of
from .strategies import observer_cases

CASES = observer_cases(6, seed=41)


def _kronecker_part(st, chi):
    """(V (x) I) blkdiag(G_k) (V (x) I)^T, formed densely: the reference."""
    G = np.zeros((st.m * st.N,) * 2)
    for k, mu in enumerate(st.mu):
        G[k * st.N:(k + 1) * st.N, k * st.N:(k + 1) * st.N] = st.A_bk - chi * mu * st.T_inv
    U = np.kron(st.V, np.eye(st.N))
    return U @ G @ U.T


@pytest.mark.parametrize("case", range(len(CASES)))
def test_the_parts_rebuild_the_error_matrix(case):
    pr, des = CASES[case]
    st = ErrorMatrixStructure(pr, des)
    assert st.rank == sum(C.shape[0] for C in des.C_list) + pr.m
    for chi in (0.0, 3.0, 1e4):
        W = error_matrix(pr, des, chi)
        rebuilt = _kronecker_part(st, chi) + st.P @ st.Qt
        assert np.linalg.norm(rebuilt - W) <= 1e-13 * np.linalg.norm(W)


@pytest.mark.parametrize("case", range(len(CASES)))
def test_structured_solves_are_backward_stable(case):
    """||(W - sigma I) y - x|| within a few units of rounding of ||W - sigma I|| ||y||, for
    S and S^T, where a dense LU's are."""
    pr, des = CASES[case]
    st = ErrorMatrixStructure(pr, des)
    rng = np.random.default_rng(case)
    for chi in (0.5, 50.0, 5e4):
        A = error_matrix(pr, des, chi) - np.eye(pr.m * pr.N)
        S = st.shifted(chi, 1.0)
        X = rng.standard_normal((A.shape[0], 3))
        scale = np.linalg.norm(A, 2)
        for y, B in ((S.solve(X), A), (S.solve_transpose(X), A.T)):
            res = np.linalg.norm(B @ y - X, axis=0) / (scale * np.linalg.norm(y, axis=0))
            assert np.all(res < 1e3 * np.finfo(float).eps), res


def test_structured_cayley_readings_are_eigenpairs_of_the_grid():
    """On the stripes grid at 7 x 7 and chi = 1e3 (several unstable eigenvalues): each Ritz
    value through the structure is an eigenvalue of W (its dense spectrum), the rightmost
    one found is the dense LU path's, and its condition is inverse iteration's."""
    from ocp.linalg import eigenvalue_condition
    sc = load_scenario("stripes_7x7")
    pr = sc.problem
    des = design_of(pr)
    W = error_matrix(pr, des, 1e3)
    dense = cayley_eigenpairs(W)
    fast = cayley_eigenpairs(W, solver=ErrorMatrixStructure(pr, des).shifted(1e3, 1.0))
    scale = np.linalg.norm(W, 2)
    assert np.all(fast.residuals < 1e-8 * scale)
    w = np.linalg.eigvals(W)
    for lam in fast.values:
        assert np.abs(w - lam).min() <= 1e-6 * scale
    i, j = int(np.argmax(fast.values.real)), int(np.argmax(dense.values.real))
    assert fast.values[i] == pytest.approx(dense.values[j], abs=1e-8 * scale)
    assert fast.conditions()[i] == pytest.approx(eigenvalue_condition(W, fast.values[i]),
                                                 rel=1e-4)


@pytest.mark.parametrize("case", range(len(CASES)))
def test_structured_splits_are_the_dense_ones(case):
    """The slow-fast split through the structure against the dense blocks' split: the same
    fast manifold, slow and fast blocks and coupling, at chi where the split converges
    (both, or neither). The dense blocks carry the basis change's rounding of chi M, whose
    consensus row is zero only in exact arithmetic: the bound is a few units of it."""
    from ocp.observer import coupling_direction
    from ocp.observer.slow_fast import SlowFastSystem
    pr, des = CASES[case]
    st = ErrorMatrixStructure(pr, des)
    eps = np.finfo(float).eps
    for chi in (1e3, 1e5):
        dense = SlowFastSystem(pr, des).split(chi)
        fast = SlowFastSystem(pr, des, structure=st).split(chi)
        assert dense.converged == fast.converged
        if not dense.converged:
            continue
        level = 64 * eps * pr.m * (np.linalg.norm(error_matrix(pr, des, 0.0))
                                   + chi * np.linalg.norm(coupling_direction(pr, des)))
        assert dense.slow_abscissa == pytest.approx(fast.slow_abscissa, abs=level)
        for f in ("H", "slow", "fast", "coupling"):
            a, b = getattr(dense, f), getattr(fast, f)
            assert np.linalg.norm(a - b) <= level * max(np.linalg.norm(a), 1.0), (chi, f)
