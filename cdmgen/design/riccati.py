"""The continuous algebraic Riccati equation, solved so that the gain is the same on every machine.

LAPACK's Schur-based solvers (scipy's ``solve_continuous_are``, behind python-control's
``lqr`` and ``lqe``) give a solution whose last bits depend on the BLAS kernels the CPU
selects. Here that solution is only the start of a Newton-Kleinman iteration whose residual
is evaluated in high precision (:mod:`cdmgen.hiprec`) from the problem's float64 matrices
read exactly; each correction solves the Lyapunov equation of the Newton step in float64
(its error only slows the convergence, it does not reach the limit), until the correction
is below 2^-150 of the solution. The gain ``R^-1 B' X`` is then rounded once.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .. import hiprec

Array = NDArray[np.float64]
_STOP_BITS = 150
_MAX_STEPS = 12


def _norm(m: hiprec.MpMatrix) -> hiprec.Mp:
    return max((abs(x) for r in m for x in r), default=hiprec.MP.mpf(0))


def care_gain(a: Array, b: Array, q: Array, r: Array, x0: Array) -> Array:
    """The gain ``K = R^-1 B' X`` of the stabilizing solution of ``A'X + XA - XBR^-1B'X + Q = 0``.

    Parameters
    ----------
    a, b, q, r : ndarray
        The problem (n x n, n x m, n x n symmetric, m x m symmetric positive definite), read
        exactly as the float64 numbers they hold.
    x0 : ndarray
        A float approximation of the stabilizing solution (e.g. LAPACK's); its own rounding
        errors do not show in the result.

    Returns
    -------
    ndarray
        ``K`` (m x n), each entry the float64 nearest the exact gain of the problem.

    Raises
    ------
    ArithmeticError
        When the iteration does not converge (no stabilizing solution near ``x0``).
    """
    ah, bh, qh = hiprec.matrix(a.tolist()), hiprec.matrix(b.tolist()), hiprec.matrix(q.tolist())
    rinv_bt = hiprec.mul(hiprec.inverse(hiprec.matrix(r.tolist())), hiprec.transpose(bh))
    at = hiprec.transpose(ah)
    x = hiprec.matrix(((x0 + x0.T) / 2).tolist())
    stop = hiprec.MP.ldexp(1, -_STOP_BITS)
    for _ in range(_MAX_STEPS):
        k = hiprec.mul(rinv_bt, x)
        res = hiprec.add(hiprec.add(hiprec.mul(at, x), hiprec.mul(x, ah)),
                         hiprec.add(qh, hiprec.mul(hiprec.mul(x, bh), k), -1))
        acl = hiprec.to_array(hiprec.add(ah, hiprec.mul(bh, k), -1))
        # Newton step: Acl' D + D Acl = -res (scipy solves M D + D M^H = Y)
        d = scipy.linalg.solve_continuous_lyapunov(acl.T, -hiprec.to_array(res))
        d = (d + d.T) / 2
        x = hiprec.add(x, hiprec.matrix(d.tolist()))
        step = _norm(hiprec.matrix(d.tolist()))
        if step <= stop * _norm(x):
            break
    else:
        raise ArithmeticError("the Riccati refinement did not converge")
    k = hiprec.mul(rinv_bt, x)
    # the refinement polishes LAPACK's solution, it must not wander to another one (from a
    # poor start Newton's method can reach a solution that does not stabilize)
    moved = float(_norm(hiprec.add(x, hiprec.matrix(x0.tolist()), -1)) / _norm(x))
    acl = hiprec.to_array(hiprec.add(ah, hiprec.mul(bh, k), -1))
    if not moved < 1e-3 or not bool(np.all(np.linalg.eigvals(acl).real < 0)):
        raise ArithmeticError("the Riccati refinement left the stabilizing solution")
    err = hiprec.MP.ldexp(step * _norm(rinv_bt) * len(x), 8)
    if not all(hiprec.rounds_unambiguously(v, err) for row in k for v in row):
        raise ArithmeticError("the Riccati gain cannot be rounded unambiguously")
    return hiprec.to_array(k)
