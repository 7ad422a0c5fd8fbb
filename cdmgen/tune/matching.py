"""The CDM matching of one loop in float64 (the tuner's copy of :mod:`cdmgen.design.diophantine`).

The same unknowns (the free coefficients of Ac and of every Bc row, one of Ac's fixed to 1 by
the normalisation, the user's pinned ones known), the same default selection of matched
powers (the lowest ones) and a guard on its scaled condition: where the exact solve would
choose another selection, or find the system singular, the float one refuses the point
instead of answering differently.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[Any]    # float64 arrays (shapes in the docstrings)
CArray = NDArray[Any]   # complex128 arrays

COND_LIMIT = 1e10   # scaled condition above which the float solve is refused (exact: 1e12)


def trim(p: Array) -> Array:
    """Leading zeros removed (a zero polynomial stays one coefficient)."""
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else p[-1:]



@dataclass(frozen=True)
class Degrees:
    """The controller degrees of one loop.

    Attributes
    ----------
    nc : int
        Degree of the free part of Ac.
    mc : tuple of int
        Degree of the free part of each Bc row.
    """

    nc: int
    mc: tuple[int, ...]

    def names(self) -> list[tuple[str, int | None, int]]:
        """``(name, row, power)`` of every coefficient: l's ascending, then k's by row."""
        out: list[tuple[str, int | None, int]] = [(f"l{i}", None, i)
                                                  for i in range(self.nc + 1)]
        k = 0
        for j, m in enumerate(self.mc):
            for i in range(m + 1):
                out.append((f"k{k}", j, i))
                k += 1
        return out

    def name_of(self, row: int | None, power: int) -> str | None:
        """The name of the coefficient at ``(row, power)``, None when there is none."""
        for name, r, p in self.names():
            if r == row and p == power:
                return name
        return None

    def where(self, name: str) -> tuple[int | None, int] | None:
        """``(row, power)`` of a named coefficient, None when the structure has none."""
        for n, r, p in self.names():
            if n == name:
                return r, p
        return None


def n_unknowns(deg: Degrees, n_fixed: int) -> int:
    """Unknowns of the matching (lambda excluded).

    All coefficients less the normalised one and the fixed ones.
    """
    return len(deg.names()) - 1 - n_fixed


def gammas_needed(deg: Degrees, n_fixed: int) -> int:
    """How many stability indices the matching uses (gamma_1..gamma_k), at least one."""
    return max(n_unknowns(deg, n_fixed) - 1, 1)


def target(gammas: Sequence[float], tau: float, n: int) -> Array:
    """Ascending CDM target coefficients ``c_0..c_n`` (NaN beyond the gammas)."""
    out = np.full(n + 1, np.nan)
    for i in range(n + 1):
        if i == 0:
            out[i] = 1.0
        elif i == 1:
            out[i] = tau
        elif i - 1 <= len(gammas):
            lg = i * math.log(tau) - sum(j * math.log(gammas[i - j - 1]) for j in range(1, i))
            out[i] = math.exp(lg)
    return out


def _asc(p: Array, n: int) -> Array:
    """Descending coefficients to an ascending vector of length n + 1."""
    out = np.zeros(n + 1)
    r = np.asarray(p, dtype=float)[::-1]
    out[:len(r)] = r
    return out


@dataclass(frozen=True)
class LoopPlant:
    """The polynomials one loop is matched on, and its fixed structure.

    Attributes
    ----------
    ap : ndarray
        Plant denominator (descending), the modes no controller moves divided out.
    bp : tuple of ndarray
        Plant numerators, one per measured output.
    ac_fixed : ndarray
        Fixed factor of Ac.
    bc_fixed : tuple of ndarray
        Fixed factor of each Bc row.
    normalize : str
        ``l0`` or ``leading``.
    """

    ap: Array
    bp: tuple[Array, ...]
    ac_fixed: Array
    bc_fixed: tuple[Array, ...]
    normalize: str


def solve_loop(lp: LoopPlant, deg: Degrees, fixed: dict[str, float],
               gammas: Sequence[float], tau: float,
               target_coeffs: Sequence[float] | None = None
               ) -> tuple[Array, tuple[Array, ...]] | None:
    """The CDM matching of one loop in float64: Ac and the Bc rows, or None.

    Parameters
    ----------
    lp : LoopPlant
        The loop's polynomials.
    deg : Degrees
        Controller degrees.
    fixed : dict
        Pinned coefficients by name.
    gammas : sequence of float
        gamma_1, gamma_2, ... (ascending).
    tau : float
        Equivalent time constant [s].
    target_coeffs : sequence of float, optional
        An explicit target (descending, ``design.target``) in place of gammas and tau.

    Returns
    -------
    (ndarray, tuple of ndarray) or None
        ``Ac`` and ``Bc_j`` (descending); None when the default selection of matched powers
        is singular or ill-conditioned (the exact solve would pick another one), lambda
        vanishes, or the target is too short.
    """
    names = deg.names()
    basis: list[Array] = []
    base_ac = np.polymul(lp.ac_fixed, lp.ap)
    for _name, row, power in names:
        base = base_ac if row is None else np.polymul(lp.bc_fixed[row], lp.bp[row])
        basis.append(np.concatenate([base, np.zeros(power)]))
    n = max(len(trim(b)) - 1 for b in basis)
    norm = "l0" if lp.normalize == "l0" else f"l{deg.nc}"
    known = {norm: 1.0, **fixed}
    p0 = np.zeros(n + 1)
    cols = []
    unknown_names = []
    for (name, _r, _p), b in zip(names, basis, strict=True):
        asc = _asc(b, n)
        if name in known:
            p0 += known[name] * asc
        else:
            cols.append(asc)
            unknown_names.append(name)
    rows = len(cols) + 1
    if rows > n + 1:
        return None
    if target_coeffs is not None:
        t_asc = _asc(np.asarray(target_coeffs, dtype=float), n)
        t_asc = t_asc / t_asc[0]
        t_asc[len(target_coeffs):] = np.nan
        scale_tau = t_asc[1] if n >= 1 and t_asc[1] > 0 else 1.0
    else:
        t_asc = target(gammas, tau, n)
        scale_tau = tau
    if np.any(~np.isfinite(t_asc[:rows])):
        return None
    mat = np.column_stack([*(c[:rows] for c in cols), -t_asc[:rows]]) if cols else \
        (-t_asc[:rows])[:, None]
    with np.errstate(all="ignore"):
        sc = mat * (scale_tau ** -np.arange(rows, dtype=float))[:, None]
        sc = sc / np.maximum(np.max(np.abs(sc), axis=1, keepdims=True), 1e-300)
        sc = sc / np.maximum(np.max(np.abs(sc), axis=0, keepdims=True), 1e-300)
        if not np.all(np.isfinite(sc)):
            return None
        sv = np.linalg.svd(sc, compute_uv=False)
    if sv[-1] == 0 or sv[0] / sv[-1] > COND_LIMIT:
        return None
    x = np.linalg.solve(mat, -p0[:rows])
    if not np.all(np.isfinite(x)) or x[-1] == 0:
        return None
    values = dict(known)
    values.update(zip(unknown_names, x[:-1], strict=True))
    ac_free = np.zeros(deg.nc + 1)
    bc_free = [np.zeros(m + 1) for m in deg.mc]
    for name, row, power in names:
        if row is None:
            ac_free[deg.nc - power] = values[name]
        else:
            bc_free[row][deg.mc[row] - power] = values[name]
    ac = np.polymul(lp.ac_fixed, ac_free)
    bc = tuple(np.polymul(f, b) for f, b in zip(lp.bc_fixed, bc_free, strict=True))
    return ac, bc
