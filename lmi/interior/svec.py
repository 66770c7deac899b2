"""The svec algebra of the barrier methods: symmetric N x N matrices as their upper triangles.

A symmetric direction dT is a vector of its upper-triangle entries (svec coordinates, the
diagonal weighted 1/2 where two flat positions coincide). The Hessian of -logdet along such
directions is S^T K S for Kronecker products K; these helpers gather S^T K S from a
flattened K, or from the N x N blocks of K directly, without forming it.
"""

import numpy as np

__all__ = ["svec_pairs", "svec_indices", "svec_gather", "sym_kron_index", "sym_kron_svec"]


def svec_pairs(N, iu):
    """Flat positions (a N + b, b N + a) of each svec coordinate (a, b) in vec(X), and the
    weight 1/2 of a diagonal coordinate (whose two positions coincide)."""
    a, b = iu
    return a * N + b, b * N + a, np.where(a == b, 0.5, 1.0)


def svec_indices(N, iu, layout="pq,rs"):
    """Flat indices and weights giving S^T K S (flattened) from a flattened N^2 x N^2 K.

    ``layout`` "pq,rs": K[(p, q), (r, s)] (a Kronecker product's own layout);
    "pr,qs": the same numbers stored as M[(p, r), (q, s)].
    """
    a, b = iu
    n2 = N * N
    pairs = ((a, b), (b, a))                         # the two entries of each svec coordinate
    idx = []
    for (p_, q_) in pairs:
        for (r_, s_) in pairs:
            P, Q, R, S = p_[:, None], q_[:, None], r_[None, :], s_[None, :]
            if layout == "pq,rs":
                idx.append(((P * N + Q) * n2 + (R * N + S)).ravel())
            else:
                idx.append(((P * N + R) * n2 + (Q * N + S)).ravel())
    wd = svec_pairs(N, iu)[2]
    return idx, (wd[:, None] * wd[None, :]).ravel()


def svec_gather(K, flat):
    """Rows of K (each a flattened N^2 x N^2 matrix) restricted to svec: S^T K S, flattened."""
    idx, w = flat
    return (np.take(K, idx[0], axis=1) + np.take(K, idx[1], axis=1) + np.take(K, idx[2], axis=1)
            + np.take(K, idx[3], axis=1)) * w


def sym_kron_index(N, iu):
    """Flat positions in an N x N block of the index pairs that :func:`sym_kron_svec`
    combines, and the svec weights."""
    a, b = iu
    w = np.where(a == b, 0.5, 1.0)

    def flat(x, y):
        return (x[:, None] * N + y[None, :]).ravel()

    pairs = ((flat(a, a), flat(b, b)), (flat(a, b), flat(b, a)),
             (flat(b, a), flat(a, b)), (flat(b, b), flat(a, a)))
    return pairs, (w[:, None] * w[None, :]).ravel()


def sym_kron_svec(U, V, index):
    """S^T K S for a batch of K[(p, q), (r, s)] = U[p, r] V[q, s], without forming K.

    U, V : (B, N, N); returns (B, n_s^2) in the svec coordinates (the upper triangle, with
    weight 1/2 on each diagonal coordinate): the four entries of K that each pair of svec
    coordinates (p, q), (r, s) collects, U[p,r] V[q,s] + U[p,s] V[q,r] + U[q,r] V[p,s]
    + U[q,s] V[p,r], gathered straight from the N x N blocks (``index`` from
    :func:`sym_kron_index`).
    """
    pairs, w = index
    Uf, Vf = U.reshape(U.shape[0], -1), V.reshape(V.shape[0], -1)
    out = np.take(Uf, pairs[0][0], axis=1) * np.take(Vf, pairs[0][1], axis=1)
    for iu_, iv_ in pairs[1:]:
        out += np.take(Uf, iu_, axis=1) * np.take(Vf, iv_, axis=1)
    return out * w

