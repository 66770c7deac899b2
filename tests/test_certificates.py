"""Structured LMI certificates: decided where the unstructured eigenvalue test cannot decide.

Every LMI of the chi ladder but the Schur one has the form base - 2 c (L_1 (x) I) < 0. On the
7 x 7 grids c ~ 1e14 buries the eigenvalues near the consensus block (~ 1/m) below the
rounding level of the matrix's norm; the consensus-basis reduction decides them. These tests
construct problems whose exact threshold c* is known in closed form and check the decisions
against it, and against the direct eigenvalue test wherever that one can decide.
"""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from lmi.proofs.certificate import ConsensusLMI, direct_definiteness, power_of_two
from ocp.linalg import abscissa_with_level

from .strategies import connected_graphs


def _constructed(graph, N, seed, scale=1.0):
    """A symmetric base with U_c^T base U_c = -I / m and its exact threshold c*.

    ``scale`` multiplies the coupling block B_cr by sqrt(scale), so c* grows with it through
    B_rc B_cc^{-1} B_cr while B_cc stays -I/m (as on the 7 x 7 grids, where ||B_cr|| ~ 3e6).

    With B = Q^T base Q in the orthonormal consensus basis Q = [U_c, U_r], the LMI holds
    iff 2 c I > D^{-1/2} S D^{-1/2}, S = B_rr - B_rc B_cc^{-1} B_cr (Schur complement), so
    c* = lambda_max(D^{-1/2} S D^{-1/2}) / 2: built here from eigh of the small L_1, not
    by the code under test.
    """
    rng = np.random.default_rng(seed)
    L1 = graph.laplacian.astype(float)
    m = L1.shape[0]
    w, V = np.linalg.eigh(L1)
    Q1 = np.kron(V, np.eye(N))                       # first N columns: the consensus block
    k = m * N
    G = rng.normal(size=(k, k))
    B = (G + G.T) / 2
    B[:N, N:] *= np.sqrt(scale)
    B[N:, :N] *= np.sqrt(scale)
    B[:N, :N] = -np.eye(N) / m
    base = Q1 @ B @ Q1.T
    S = B[N:, N:] - B[N:, :N] @ np.linalg.solve(B[:N, :N], B[:N, N:])
    dh = np.kron(w[1:], np.ones(N)) ** -0.5
    c_star = float(np.linalg.eigvalsh(dh[:, None] * S * dh[None, :]).max() / 2)
    return (base + base.T) / 2, L1, c_star


@given(connected_graphs(min_n=3, max_n=6), st.integers(1, 3), st.integers(0, 2 ** 16))
def test_consensus_reduction_decides_at_the_constructed_threshold(graph, N, seed):
    base, L1, c_star = _constructed(graph, N, seed)
    above = ConsensusLMI(base, L1, N, c_star * (1 + 1e-6)).reduced()
    below = ConsensusLMI(base, L1, N, c_star * (1 - 1e-6)).reduced()
    assert above.margin > above.level, above
    assert below.margin < -below.level, below
    # wherever the direct test decides (moderate c), it agrees with the reduction
    for c in (c_star * 1.5, c_star * 0.5):
        M = base - 2 * c * np.kron(L1, np.eye(N))
        direct = direct_definiteness(M, -1)
        reduced = ConsensusLMI(base, L1, N, c).reduced()
        if direct.decided and reduced.decided:
            assert (direct.margin > 0) == (reduced.margin > reduced.level)


def test_reduction_decides_what_rounding_hides_from_the_direct_test():
    """c* ~ 1e13 against a consensus block of -1/m: the direct test is at its rounding level."""
    from ocp import path_graph
    base, L1, c_star = _constructed(path_graph(5), 3, 7, scale=1e13)
    assert c_star > 1e12
    for sign, c in ((+1, c_star * (1 + 1e-6)), (-1, c_star * (1 - 1e-6))):
        M = base - 2 * c * np.kron(L1, np.eye(3))
        direct = direct_definiteness(M, -1)
        assert abs(direct.margin) <= direct.level     # cannot be decided directly
        lmi = ConsensusLMI(base, L1, 3, c)
        reduced = lmi.reduced()
        assert sign * reduced.margin > reduced.level, reduced
        best = lmi.definiteness()        # what the certifier uses: certified only above c*
        assert (best.margin > best.level) == (sign > 0)


def test_power_of_two_scaling_is_exact(rng):
    X = rng.normal(size=(4, 6)) * 1e7
    s = power_of_two(1 / 3e7)
    assert np.log2(s) == np.round(np.log2(s))
    assert np.array_equal((s * X) / s, X)    # no rounding either way


def test_abscissa_level_marks_undecidable_stability():
    W = np.diag([-1e17, 1e-3])     # unstable by 1e-3, but ||W|| = 1e17
    a, level = abscissa_with_level(W)
    assert a == pytest.approx(1e-3) and abs(a) < level
    a2, level2 = abscissa_with_level(np.diag([-2.0, -1e-3]))
    assert a2 < -level2
