"""Structured singular value of a complex diagonal perturbation: bounds, batched.

For ``M`` (n x n, complex) and ``Delta = diag(delta_1, ..., delta_n)`` with complex
``delta_i``, ``mu(M) = 1 / min{ max |delta_i| : det(I - M Delta) = 0 }``. It is bracketed by

- an upper bound ``min_D sigma_max(D M D^-1)`` over positive diagonal ``D`` (every ``D``
  gives a valid bound; Osborne balancing starts the search and a descent on ``log D``, along
  the gradient ``sigma (|u_i|^2 - |v_i|^2)`` of the top singular pair, improves it; the best
  value seen is kept, so an unconverged descent is still an upper bound), and
- a lower bound: a perturbation that *is* destabilizing, ``Delta = Q / lambda`` with ``Q``
  diagonal unitary and ``lambda`` an eigenvalue of ``Q M`` (``rho(Q M) <= mu(M)`` for every
  such ``Q``), its phases taken from the top singular vectors at the optimal scaling and then
  improved coordinate by coordinate.

A margin computed from the upper bound is *guaranteed* (no smaller perturbation of that
structure destabilizes); the lower bound exhibits a destabilizing one, so the true margin
lies between the two. For n = 1 both equal ``|M|``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

CArray = NDArray[np.complex128]
Array = NDArray[np.float64]

LOG_D_LIMIT = 18.0  # |log d_i| at most this (a channel without coupling drives d to 0 or inf)


def _sigma_max(m: CArray) -> Array:
    """Largest singular value of each matrix of a stack (N, n, n), exactly (LAPACK)."""
    h = np.conj(np.swapaxes(m, -1, -2)) @ m
    return np.asarray(np.sqrt(np.maximum(np.linalg.eigvalsh(h)[..., -1], 0.0)), dtype=float)


def _top_pair(m: CArray) -> tuple[Array, CArray, CArray]:
    """``sigma_max`` and its singular vectors ``u``, ``v`` (``m v = sigma u``) of a stack."""
    h = np.conj(np.swapaxes(m, -1, -2)) @ m
    lam, vec = np.linalg.eigh(h)
    sig = np.sqrt(np.maximum(lam[:, -1], 0.0))
    v = vec[:, :, -1]
    u = (m @ v[:, :, None])[:, :, 0] / np.where(sig > 0, sig, 1.0)[:, None]
    return np.asarray(sig, dtype=float), np.asarray(u, dtype=complex), np.asarray(v, dtype=complex)


def _scaled(m: CArray, x: Array) -> CArray:
    """``D M D^-1`` for ``D = diag(exp(x))`` on a stack."""
    return np.asarray(m * np.exp(x[..., :, None] - x[..., None, :]), dtype=complex)


def osborne(m: CArray, sweeps: int = 3) -> Array:
    """Log-scalings ``x`` (N, n) that balance row and column norms of ``D M D^-1`` (Osborne).

    Parameters
    ----------
    m : ndarray
        Stack of square matrices, shape (N, n, n).
    sweeps : int
        Passes over the coordinates.

    Returns
    -------
    ndarray
        ``x``, with ``x[:, 0] = 0``; balancing minimises the Frobenius norm of the scaled
        matrix over D.
    """
    a = np.abs(m) ** 2
    n = m.shape[-1]
    a = a * (1.0 - np.eye(n))
    x = np.zeros(m.shape[:-1])
    for _ in range(sweeps):
        for i in range(n):
            e = np.exp(2.0 * x)
            row = e[:, i] * np.einsum("nk,nk->n", a[:, i, :], 1.0 / e)
            col = np.einsum("nk,nk->n", a[:, :, i], e) / e[:, i]
            ok = (col > 0) & (row > 0)
            x[ok, i] += 0.25 * np.log(col[ok] / row[ok])
            np.clip(x[:, i], -LOG_D_LIMIT, LOG_D_LIMIT, out=x[:, i])
    x -= x[:, :1]
    return np.asarray(x, dtype=float)


@dataclass(frozen=True)
class MuBounds:
    """Bounds of ``mu`` at each matrix of a stack.

    Attributes
    ----------
    upper : ndarray
        ``min_D sigma_max(D M D^-1)`` as found (a valid upper bound), shape (N,).
    log_d : ndarray
        The scalings that give it, shape (N, n).
    """

    upper: Array
    log_d: Array


def mu_upper(m: CArray, iterations: int = 0, start: Array | None = None) -> MuBounds:
    """Upper bounds of ``mu`` for complex diagonal perturbations (Osborne, then descent).

    Parameters
    ----------
    m : ndarray
        Stack of square complex matrices, shape (N, n, n).
    iterations : int
        Descent steps on ``log D`` after balancing (0: the balanced bound only, cheap).
    start : ndarray, optional
        Log-scalings (N, n) to start from instead of balancing (those of a nearby matrix).

    Returns
    -------
    MuBounds
        The bound and its scalings; every value is ``sigma_max`` of a scaled matrix, hence
        an upper bound whatever the descent reached.
    """
    m = np.asarray(m, dtype=complex)
    n = m.shape[-1]
    if n == 1:
        return MuBounds(np.abs(m[:, 0, 0]).astype(float), np.zeros((m.shape[0], 1)))
    if start is not None:
        x = np.array(start, dtype=float)
        best = _sigma_max(_scaled(m, x))
    else:
        x = osborne(m)
        best = _sigma_max(_scaled(m, x))
        unscaled = _sigma_max(m)
        use0 = unscaled < best
        best = np.where(use0, unscaled, best)
        x[use0] = 0.0
    step = np.full(m.shape[0], 0.5)
    if iterations:
        sig, u, v = _top_pair(_scaled(m, x))
    mark = best.copy()
    for it in range(iterations):
        g = np.abs(u) ** 2 - np.abs(v) ** 2   # d sigma / d x, divided by sigma
        xn = np.clip(x - step[:, None] * g, -LOG_D_LIMIT, LOG_D_LIMIT)
        sn, un, vn = _top_pair(_scaled(m, xn))
        better = sn < sig * (1 - 1e-12)
        x = np.where(better[:, None], xn, x)
        sig = np.where(better, sn, sig)
        u = np.where(better[:, None], un, u)
        v = np.where(better[:, None], vn, v)
        step = np.where(better, step * 1.5, step * 0.4)
        best = np.minimum(best, sig)
        if it % 5 == 4:
            if np.all(best >= mark * (1 - 1e-7)):
                break
            mark = best.copy()
    return MuBounds(np.asarray(best, dtype=float), x)


def _rho(q: CArray, m: CArray) -> tuple[float, complex]:
    ev = np.linalg.eigvals(q[:, None] * m)
    k = int(np.argmax(np.abs(ev)))
    return float(abs(ev[k])), complex(ev[k])


@dataclass(frozen=True)
class Destabilizing:
    """A diagonal complex perturbation with ``det(I - M Delta) = 0``.

    Attributes
    ----------
    lower : float
        ``1 / max |delta_i|``: a lower bound of ``mu(M)``.
    delta : ndarray
        The perturbation's diagonal, shape (n,).
    """

    lower: float
    delta: CArray


def mu_lower(m: CArray, log_d: Array | None = None, sweeps: int = 4) -> Destabilizing:
    """A destabilizing diagonal perturbation of ``M`` (n x n), hence a lower bound of ``mu``.

    Parameters
    ----------
    m : ndarray
        One square complex matrix.
    log_d : ndarray, optional
        Scalings from :func:`mu_upper` (the start of the phase search).
    sweeps : int
        Coordinate passes over the phases.

    Returns
    -------
    Destabilizing
        ``Delta = Q / lambda`` of the best ``Q`` found.
    """
    m = np.asarray(m, dtype=complex)
    n = m.shape[0]
    if n == 1:
        m00 = complex(m[0, 0])
        if m00 == 0:
            return Destabilizing(0.0, np.array([np.inf], dtype=complex))
        return Destabilizing(abs(m00), np.array([1.0 / m00], dtype=complex))
    x = np.zeros(n) if log_d is None else np.asarray(log_d, dtype=float)
    _sig, u, v = _top_pair(_scaled(m[None], x[None]))
    ratio = v[0] / np.where(np.abs(u[0]) > 0, u[0], 1.0)
    theta = np.angle(ratio)
    best, lam = _rho(np.exp(1j * theta), m)
    trial = np.linspace(-np.pi, np.pi, 12, endpoint=False)
    width = np.pi
    for _ in range(sweeps):
        for i in range(n):
            th = np.repeat(theta[None, :], len(trial), axis=0)
            th[:, i] += trial * (width / np.pi)
            ev = np.linalg.eigvals(np.exp(1j * th)[:, :, None] * m[None])
            k = np.argmax(np.abs(ev), axis=1)
            lams = ev[np.arange(len(trial)), k]
            j = int(np.argmax(np.abs(lams)))
            if abs(lams[j]) > best:
                best, lam, theta = float(abs(lams[j])), complex(lams[j]), th[j]
        width *= 0.25
    if best <= 0:
        return Destabilizing(0.0, np.full(n, np.inf, dtype=complex))
    delta = np.exp(1j * theta) / lam
    return Destabilizing(best, np.asarray(delta, dtype=complex))


__all__ = ["Destabilizing", "MuBounds", "mu_lower", "mu_upper", "osborne"]
