"""Small dense linear algebra on stacks of matrices, for the tuner's frequency responses.

Thousands of 4 x 4 return differences per candidate: numpy's batched inverse calls LAPACK once
per matrix, while closed forms evaluated on whole arrays cost a few array operations each.
And the D-scaled upper bound of mu for the multi-loop disk margin.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .matching import Array, CArray


def inv_small(m: CArray) -> CArray:
    """Inverses of a stack of small square matrices (closed forms up to 4 x 4).

    numpy's batched inverse calls LAPACK once per matrix; for the tuner's thousands of 4 x 4
    return differences the cofactor formulas, evaluated on whole arrays, are many times
    faster (and as accurate where the loop is not near instability, where the margins it
    gives do not matter). Larger matrices go to :func:`numpy.linalg.inv`.
    """
    n = m.shape[-1]
    if n > 4:
        return np.asarray(np.linalg.inv(m))
    if n == 1:
        return np.asarray(1.0 / m)
    if n == 2:
        p, q, r, t = m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1]
        det2 = p * t - q * r
        return np.asarray(np.stack([np.stack([t, -q], -1), np.stack([-r, p], -1)], -2)
                          / det2[..., None, None])
    if n == 3:
        e = [[m[..., i, j] for j in range(3)] for i in range(3)]
        cof = [[e[(j + 1) % 3][(i + 1) % 3] * e[(j + 2) % 3][(i + 2) % 3]
                - e[(j + 1) % 3][(i + 2) % 3] * e[(j + 2) % 3][(i + 1) % 3]
                for j in range(3)] for i in range(3)]
        det = e[0][0] * cof[0][0] + e[0][1] * cof[1][0] + e[0][2] * cof[2][0]
        return np.asarray(np.stack([np.stack(row, -1) for row in cof], -2)
                          / det[..., None, None])
    a = [[m[..., i, j] for j in range(4)] for i in range(4)]
    (s0, s1, s2, s3, s4, s5), (c0, c1, c2, c3, c4, c5), det = _laplace4(a)
    b = [[a[1][1] * c5 - a[1][2] * c4 + a[1][3] * c3,
          -a[0][1] * c5 + a[0][2] * c4 - a[0][3] * c3,
          a[3][1] * s5 - a[3][2] * s4 + a[3][3] * s3,
          -a[2][1] * s5 + a[2][2] * s4 - a[2][3] * s3],
         [-a[1][0] * c5 + a[1][2] * c2 - a[1][3] * c1,
          a[0][0] * c5 - a[0][2] * c2 + a[0][3] * c1,
          -a[3][0] * s5 + a[3][2] * s2 - a[3][3] * s1,
          a[2][0] * s5 - a[2][2] * s2 + a[2][3] * s1],
         [a[1][0] * c4 - a[1][1] * c2 + a[1][3] * c0,
          -a[0][0] * c4 + a[0][1] * c2 - a[0][3] * c0,
          a[3][0] * s4 - a[3][1] * s2 + a[3][3] * s0,
          -a[2][0] * s4 + a[2][1] * s2 - a[2][3] * s0],
         [-a[1][0] * c3 + a[1][1] * c1 - a[1][2] * c0,
          a[0][0] * c3 - a[0][1] * c1 + a[0][2] * c0,
          -a[3][0] * s3 + a[3][1] * s1 - a[3][2] * s0,
          a[2][0] * s3 - a[2][1] * s1 + a[2][2] * s0]]
    return np.asarray(np.stack([np.stack(row, -1) for row in b], -2) / det[..., None, None])


def _laplace4(a: list[list[Any]]) -> tuple[tuple[Any, ...], tuple[Any, ...], Any]:
    """The 2 x 2 minors of a 4 x 4 and its determinant.

    The minors of its top rows (``s0..s5``) and bottom rows (``c0..c5``), and its
    determinant by Laplace's expansion along them (entries: arrays of every matrix).
    """
    s0 = a[0][0] * a[1][1] - a[1][0] * a[0][1]
    s1 = a[0][0] * a[1][2] - a[1][0] * a[0][2]
    s2 = a[0][0] * a[1][3] - a[1][0] * a[0][3]
    s3 = a[0][1] * a[1][2] - a[1][1] * a[0][2]
    s4 = a[0][1] * a[1][3] - a[1][1] * a[0][3]
    s5 = a[0][2] * a[1][3] - a[1][2] * a[0][3]
    c5 = a[2][2] * a[3][3] - a[3][2] * a[2][3]
    c4 = a[2][1] * a[3][3] - a[3][1] * a[2][3]
    c3 = a[2][1] * a[3][2] - a[3][1] * a[2][2]
    c2 = a[2][0] * a[3][3] - a[3][0] * a[2][3]
    c1 = a[2][0] * a[3][2] - a[3][0] * a[2][2]
    c0 = a[2][0] * a[3][1] - a[3][0] * a[2][1]
    det = s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
    return (s0, s1, s2, s3, s4, s5), (c0, c1, c2, c3, c4, c5), det


def inv_diagonal(m: CArray) -> CArray:
    """The diagonal of the inverse of a stack of small square matrices, shape (..., n).

    Each ``(M^-1)_ii`` is its principal minor over ``det M`` (closed forms up to 4 x 4, on
    contiguous arrays of every matrix's entry); larger ones go to :func:`inv_small`.
    """
    n = m.shape[-1]
    if n > 4 or n < 3:
        return np.diagonal(inv_small(m), axis1=-2, axis2=-1)
    t = np.ascontiguousarray(np.moveaxis(m, (-2, -1), (0, 1)))
    a = [[t[i, j] for j in range(n)] for i in range(n)]
    if n == 3:
        minors = [a[1][1] * a[2][2] - a[1][2] * a[2][1], a[0][0] * a[2][2] - a[0][2] * a[2][0],
                  a[0][0] * a[1][1] - a[0][1] * a[1][0]]
        det = a[0][0] * minors[0] - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0]) \
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
        return np.asarray(np.stack(minors, -1) / det[..., None])
    (s0, s1, s2, s3, s4, _s5), (_c0, c1, c2, c3, c4, c5), det = _laplace4(a)
    d = [a[1][1] * c5 - a[1][2] * c4 + a[1][3] * c3,
         a[0][0] * c5 - a[0][2] * c2 + a[0][3] * c1,
         a[3][0] * s4 - a[3][1] * s2 + a[3][3] * s0,
         a[2][0] * s3 - a[2][1] * s1 + a[2][2] * s0]
    return np.asarray(np.stack(d, -1) / det[..., None])


def mu_upper(m: CArray, iterations: int = 12) -> Array:
    """An upper bound of mu (complex diagonal uncertainty) of square matrices.

    ``min(sigma_max(M), sigma_max(D M D^-1))`` with D from Osborne balancing (the rows and
    columns of ``D M D^-1`` off the diagonal balanced in Frobenius norm): every such value
    bounds mu from above, so the margin ``1 / mu`` it gives is guaranteed.

    Parameters
    ----------
    m : ndarray, complex
        Shape (..., n, n).
    iterations : int
        Balancing sweeps.

    Returns
    -------
    ndarray
        Shape (...): the bound.
    """
    n = m.shape[-1]
    p = np.abs(m) ** 2
    off = ~np.eye(n, dtype=bool)
    p = np.where(off, p, 0.0)
    d2 = np.ones(m.shape[:-1])
    with np.errstate(all="ignore"):
        for _ in range(iterations):
            q = p * d2[..., :, None] / d2[..., None, :]
            row = q.sum(axis=-1)
            col = q.sum(axis=-2)
            ratio = np.where((row > 0) & (col > 0), np.sqrt(col / row), 1.0)
            d2 = d2 * ratio
            d2 = d2 / np.max(d2, axis=-1, keepdims=True)
        d = np.sqrt(d2)
        b = m * d[..., :, None] / d[..., None, :]
    def smax(x: CArray) -> Array:
        g = np.conj(np.swapaxes(x, -1, -2)) @ x
        return np.sqrt(np.maximum(np.linalg.eigvalsh(g)[..., -1], 0.0))

    s0 = smax(m)
    s1 = smax(np.where(np.isfinite(b), b, m))
    return np.minimum(s0, s1)
