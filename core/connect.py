"""The join cost C_connect of the authoring paper (eq. 8-9): how well segment B follows segment A.

    S_pose    = sum_l gamma_l h(v_l(i^A)) . h(v_l(j^B))
    S_move    = sum_l gamma_l g[h(v_l(j^B) - v_l(i^A)) . h(v_l'(i^A))] g[h(v_l(j^B) - v_l(i^A)) . h(v_l'(j^B))]
    C_connect = 1 / max(S_pose + S_move, EPS)^2

with g[x] = max(x, 0), h(a) = a / |a| (0 for a = 0), i^A the last frame of A,
j^B the first of B, gamma_l the link weights of ``core.motion.features.LINKS``
(normalised to sum 1). EPS = 0.05 caps the cost of opposite poses at 400.
"""
from __future__ import annotations

import numpy as np

from .motion.features import LINK_WEIGHTS

EPS = 0.05


def unit_vectors(a: np.ndarray) -> np.ndarray:
    """h(a) = a / |a| over the last axis (0 for a = 0)."""
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return np.divide(a, n, out=np.zeros_like(a), where=n > 1e-12)


# |e - x|^2 below this is a link that does not move across the join: h(0) = 0
STILL = 1e-12
BLOCK = 1 << 14  # elements per temporary array of connect_cost_matrix (128 KB: stays in cache)


def connect_cost_matrix(exit_dir: np.ndarray, exit_rate: np.ndarray, entry_dir: np.ndarray,
                        entry_rate: np.ndarray) -> np.ndarray:
    """C_connect [A, B] (float32) from poses A (their last frame) to poses B (their first frame).

    exit_dir, exit_rate : [A, L, 3] link directions v_l(i^A) and rates v_l'(i^A)
    entry_dir, entry_rate : [B, L, 3] the same at j^B

    With d = e_B - x_A, S_move's link term g[h(d) . r_A] g[h(d) . r_B] equals
    g[d . r_A] g[d . r_B] / |d|^2 (|d| > 0 scales both dot products alike), and
    each dot product expands into matrix products (d . r_A = e_B . r_A - x_A . r_A),
    so no [A, B, L, 3] array is ever formed. The expansions cancel where e_B is
    close to x_A (a source continuing into its next bar), so they run in float64,
    in blocks small enough to stay in the processor's cache.
    """
    return connect_cost_matrix_units(unit_vectors(exit_dir), unit_vectors(exit_rate), unit_vectors(entry_dir),
                                     unit_vectors(entry_rate))


def connect_cost_matrix_units(X: np.ndarray, RA: np.ndarray, E: np.ndarray, RB: np.ndarray) -> np.ndarray:
    """``connect_cost_matrix`` of directions already of unit length (or 0): a library normalises
    its join features once and takes blocks of them."""
    NA, NB = len(X), len(E)
    L = X.shape[1]
    pose_a = (X * LINK_WEIGHTS[None, :, None]).reshape(NA, -1)
    pose_b = E.reshape(NB, -1)
    nx, ne = (X * X).sum(-1), (E * E).sum(-1)  # [., L] 1, or 0 for a zero-length link
    xra, erb = (X * RA).sum(-1), (E * RB).sum(-1)
    X, RA = X.transpose(1, 0, 2).copy(), RA.transpose(1, 0, 2).copy()  # [L, A, 3]
    E, RB = E.transpose(1, 2, 0).copy(), RB.transpose(1, 2, 0).copy()  # [L, 3, B]
    out = np.empty((NA, NB), dtype=np.float32)
    nb = min(max(NB, 1), 2048)
    na = max(1, BLOCK // nb)
    for b0 in range(0, NB, nb):
        b = slice(b0, min(b0 + nb, NB))
        for a0 in range(0, NA, na):
            a = slice(a0, min(a0 + na, NA))
            s = pose_a[a] @ pose_b[b].T  # S_pose
            for l in range(L):
                d2 = X[l, a] @ E[l, :, b]
                d2 *= -2
                d2 += nx[a, l, None]
                d2 += ne[None, b, l]
                d2[d2 <= STILL] = np.inf  # h(0) = 0: the link term vanishes
                out_going = RA[l, a] @ E[l, :, b]
                out_going -= xra[a, l, None]
                np.maximum(out_going, 0, out=out_going)
                in_coming = X[l, a] @ RB[l, :, b]
                np.subtract(erb[None, b, l], in_coming, out=in_coming)
                np.maximum(in_coming, 0, out=in_coming)
                out_going *= in_coming
                out_going /= d2
                out_going *= LINK_WEIGHTS[l]
                s += out_going  # S_move
            np.maximum(s, EPS, out=s)
            s *= s
            out[a, b] = 1.0 / s
    return out


def connect_cost_pairs(exit_dir: np.ndarray, exit_rate: np.ndarray, entry_dir: np.ndarray,
                       entry_rate: np.ndarray) -> np.ndarray:
    """C_connect [n] of n pairs: from pose i (arrays [n, L, 3] at its last frame) to pose i of the
    entry arrays (at its first frame), from each pair's own gap e - x (no expansion into matrix
    products, so no cancellation to guard against)."""
    return connect_cost_units(unit_vectors(exit_dir), unit_vectors(exit_rate), unit_vectors(entry_dir), unit_vectors(entry_rate))


def connect_cost_units(x: np.ndarray, ra: np.ndarray, e: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """``connect_cost_pairs`` of directions already of unit length (or 0), h(v) of each argument:
    a library normalises its join features once and gathers pairs from them. S_move's link term
    is g[d . r_A] g[d . r_B] / |d|^2 with d = e - x, as in ``connect_cost_matrix``."""
    gap = e - x
    dot = lambda u, v: np.einsum("nlk,nlk->nl", u, v)
    n2 = dot(gap, gap)
    s_move = np.maximum(dot(gap, ra), 0) * np.maximum(dot(gap, rb), 0)
    moved = n2 > STILL  # h(0) = 0: the link term vanishes
    np.divide(s_move, n2, out=s_move, where=moved)
    s_move[~moved] = 0
    return 1.0 / np.maximum((dot(x, e) + s_move) @ LINK_WEIGHTS, EPS) ** 2
