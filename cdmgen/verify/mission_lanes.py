"""The mission's plant over lanes: one vectorised step for every lane, the scalar flight's too.

A mission plant is anything that implements :class:`LanePlant`: the true outputs of every
lane now, and one controller period with the plant inputs held (its actuators, its gusts,
its own integration inside). The batch mission (:mod:`cdmgen.verify.mission_batch`) drives N
lanes of it with the supervisor's C; verify's scalar flight (:func:`cdmgen.verify.mission.fly`)
and the reference flight (:func:`cdmgen.verify.mission_flight.fly_mission`) fly one lane of
the same plant, so a lane of a batch equals the scalar mission bit for bit.

:class:`FamilyLanes` is today's mission plant (:mod:`cdmgen.verify.mission_plant`): the
flight conditions' linear plants interpolated in forward speed, per lane (each lane may
carry its own perturbed matrices: the Monte Carlo's parameter draws). Its discretisation:
the exact ZOH ``[Phi Gamma]`` of the interpolated continuous plant at :data:`SUBDIV` equal
sub-intervals of each interval between the conditions' trim speeds (the nodes), and between
two nodes the linear interpolation of those discrete matrices at the lane's speed (taken at
the start of each step, clamped to the trim range). Measured on the R-50 family (hover and
15 ft/s), the interpolated ``[Phi Gamma]`` differ from the exact ZOH at the lane's speed by at
most 9e-7 (2 nodes: 8e-6), where freezing the speed to a 0.05 ft/s grid (this plant's
former discretisation) differs by 2.5e-4: the interpolation is the more accurate, and it needs
no matrix exponential per lane and step. Every sum runs in a fixed order (products of every
term, then the adds left to right, as :class:`cdmgen.verify.plant.LaneAffine`), never
``@``: a lane's bits do not depend on the other lanes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..codegen.discretize import zoh_batch
from .compile import CModule
from .mission_plant import SPEED, PlantFamily

Array = NDArray[np.float64]

#: Sub-intervals (exact ZOH nodes) per interval between two conditions' trim speeds.
SUBDIV = 4


class LanePlant(Protocol):
    """The plant of N missions: what the batch mission and the scalar flights step.

    Attributes
    ----------
    states, inputs, outputs : tuple of str
        Signal names (``outputs`` are the rows of :meth:`output`, ``inputs`` those of the
        array given to :meth:`advance`).
    lanes : int
        Number of lanes.
    description : str
        One line: what the plant is.
    """

    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    lanes: int

    @property
    def description(self) -> str:
        """One line: what the plant is."""
        ...

    def output(self) -> Array:
        """The true outputs of every lane now, (p, N) float64."""
        ...

    def advance(self, u: Array) -> None:
        """One controller period with the plant inputs ``u`` (m, N) held."""
        ...

    def finite(self) -> NDArray[np.bool_]:
        """(N,): the lanes whose state is finite."""
        ...


#: ``affine(m, z, out)``: ``out[i, l] = sum_j m[i, j, l] z[j, l]`` (``m`` (rows, k, N)
#: lanes last, or (rows, k) shared by every lane; ``z`` (k, N); ``out`` (rows, N)), each row
#: summed left to right from the ``j = 0`` product, every product and sum rounded separately.
Affine = Callable[[Array, Array, Array], Array]


def numpy_affine(m: Array, z: Array, out: Array) -> Array:
    """:data:`Affine` in numpy (the order of ``name_batch_rows``, so the same bits)."""
    k = m.shape[1]
    if k == 0:
        out[...] = 0.0
        return out
    with np.errstate(all="ignore"):
        prod = (m if m.ndim == 3 else m[:, :, None]) * z[None, :, :]
        out[...] = prod[:, 0]
        for j in range(1, k):
            out += prod[:, j]
    return out


#: ``blend(base, slope, w, z, out)``: ``out = base z + w (slope z)`` per lane (lanes last,
#: ``base`` and ``slope`` (rows, k, N), ``w`` (N,)), in the order of :func:`numpy_blend`.
Blend = Callable[[Array, Array, Array, Array, Array], Array]


def numpy_blend(affine: Affine, base: Array, slope: Array, w: Array, z: Array, out: Array,
                scratch: Array) -> Array:
    """``a = base z; b = slope z; b *= w; a += b`` (each sum as :data:`Affine`)."""
    affine(base, z, out)
    affine(slope, z, scratch)
    with np.errstate(all="ignore"):
        scratch *= w
        out += scratch
    return out


def c_blend(mod: CModule) -> Blend:
    """:func:`numpy_blend` by the module's ``name_batch_blend`` in one pass (the same bits)."""
    fn = getattr(mod.lib, f"{mod.name}_batch_blend")
    f = mod.ffi.from_buffer

    def blend(base: Array, slope: Array, w: Array, z: Array, out: Array) -> Array:
        for a in (base, slope, w, z, out):
            assert a.flags.c_contiguous
        fn(z.shape[1], base.shape[0], base.shape[1], f("double[]", base),
           f("double[]", slope), f("double[]", w), f("double[]", z),
           f("double[]", out, require_writable=True))
        return out

    return blend


def c_affine(mod: CModule) -> Affine:
    """:data:`Affine` by the compiled module's ``name_batch_rows`` (``batch_driver.c``).

    Compiled with ``-ffp-contract=off``: every product and sum rounded separately, in the
    order of :func:`numpy_affine`, so the two give the same bits.
    """
    fn = getattr(mod.lib, f"{mod.name}_batch_rows")
    f = mod.ffi.from_buffer

    def affine(m: Array, z: Array, out: Array) -> Array:
        assert m.flags.c_contiguous and z.flags.c_contiguous and out.flags.c_contiguous
        assert m.shape[:2] == (out.shape[0], z.shape[0]) and z.shape[1] == out.shape[1]
        fn(z.shape[1], m.shape[0], m.shape[1], f("double[]", m), int(m.ndim == 3),
           f("double[]", z), f("double[]", out, require_writable=True))
        return out

    return affine


class FamilyLanes:
    """The conditions' plants interpolated in speed, N lanes (see the module docstring).

    Parameters
    ----------
    family : PlantFamily
        The nominal family (speeds, signals, output matrix, sample time).
    lanes : int
        Number of lanes.
    a, b : ndarray, optional
        Per condition (in ``family.speeds`` order) and lane, the continuous ``A`` (C, N, n, n)
        and ``B`` (C, N, n, m) (the Monte Carlo's perturbed plants; default: the family's
        own for every lane).
    x0 : ndarray, optional
        Initial states (n, N) (default zero: the trim of the slowest condition).
    affine : callable, optional
        The fixed-order matrix products (:data:`Affine`): :func:`c_affine` of a compiled
        module (fast), by default :func:`numpy_affine` (the same bits).
    blend : callable, optional
        The interpolated step in one pass (:data:`Blend`, :func:`c_blend`; default
        :func:`numpy_blend` with ``affine``: the same bits).
    compose : callable, optional
        ``compose(phi, gam)``: from the exact ZOH at the nodes, (K, n, n) and (K, n, m)
        over every node and lane, the rows of the step map (K, r, r + q) that are
        interpolated instead of ``[Phi Gamma]``: the state is then its r rows and
        :meth:`advance` takes q inputs (:class:`cdmgen.verify.mission_envlanes.EnvLanes`:
        a frame of sub-steps; ``family.c`` must then have r columns).
    """

    def __init__(self, family: PlantFamily, lanes: int, a: Array | None = None,
                 b: Array | None = None, x0: Array | None = None,
                 affine: Affine | None = None, blend: Blend | None = None,
                 compose: Callable[[Array, Array], Array] | None = None) -> None:
        self.family = family
        self.states, self.inputs, self.outputs = family.states, family.inputs, family.outputs
        self.lanes = lanes
        n, mi = len(family.states), len(family.inputs)
        nc = len(family.speeds)
        if a is None or b is None:
            a = np.stack([np.broadcast_to(mat[0], (lanes, n, n)) for mat in family.matrices])
            b = np.stack([np.broadcast_to(mat[1], (lanes, n, mi)) for mat in family.matrices])
        if a.shape != (nc, lanes, n, n) or b.shape != (nc, lanes, n, mi):
            raise ValueError(f"per-lane plants of shape {(nc, lanes, n, n)} and "
                             f"{(nc, lanes, n, mi)} expected, got {a.shape} and {b.shape}")
        sp = np.array(family.speeds, dtype=float)
        if nc == 1:
            nodes, an, bn = sp, a, b
        else:
            nodes = np.concatenate([np.linspace(sp[i], sp[i + 1], SUBDIV + 1)[:-1]
                                    for i in range(nc - 1)] + [sp[-1:]])
            seg = np.minimum(np.searchsorted(sp, nodes, side="right") - 1, nc - 2)
            w = (nodes - sp[seg]) / (sp[seg + 1] - sp[seg])
            an = a[seg] + w[:, None, None, None] * (a[seg + 1] - a[seg])
            bn = b[seg] + w[:, None, None, None] * (b[seg + 1] - b[seg])
        kn = nodes.size
        phi, gam = zoh_batch(an.reshape(kn * lanes, n, n), bn.reshape(kn * lanes, n, mi),
                             family.sample_time)
        tab = np.concatenate([phi, gam], axis=2) if compose is None else compose(phi, gam)
        n, mi = tab.shape[1], tab.shape[2] - tab.shape[1]
        #: exact ZOH ``[Phi Gamma]`` at the nodes, (nodes, n, n + m, N): lanes last
        self._table = np.ascontiguousarray(
            tab.reshape(kn, lanes, n, n + mi).transpose(0, 2, 3, 1))
        self.nodes = nodes
        self._i_speed = family.states.index(SPEED)
        self._affine = affine or numpy_affine
        self._blend = blend
        self._c = np.ascontiguousarray(family.c, dtype=float)
        self.x = np.zeros((n, lanes)) if x0 is None else np.array(x0, dtype=float, copy=True)
        self._z = np.zeros((n + mi, lanes))
        self._seg = np.full(lanes, -1, dtype=np.intp)
        self._base = np.zeros((n, n + mi, lanes))
        self._slope = np.zeros((n, n + mi, lanes))
        self._a = np.zeros((n, lanes))
        self._b = np.zeros((n, lanes))
        self.n, self.m = n, mi

    @classmethod
    def compiled(cls, family: PlantFamily, lanes: int, mod: CModule, a: Array | None = None,
                 b: Array | None = None) -> FamilyLanes:
        """The plant with its sums in a compiled module's batch driver (the same bits)."""
        return cls(family, lanes, a, b, affine=c_affine(mod), blend=c_blend(mod))

    @property
    def description(self) -> str:
        """One line: the family, interpolated how."""
        fam = self.family
        if len(fam.speeds) == 1:
            return fam.description
        pts = ", ".join(f"{nm} at {SPEED} = {s:g}" for nm, s in zip(fam.names, fam.speeds,
                                                                     strict=True))
        return (f"the conditions' coupled plants interpolated linearly in the vehicle's "
                f"speed {SPEED} ({pts}; clamped outside): exact ZOH at {self.nodes.size} "
                f"speeds, interpolated linearly between them at each step's speed")

    def output(self) -> Array:
        """``y = C x`` (p, N), each row a fixed-order sum over the states."""
        y = np.empty((len(self.outputs), self.lanes))
        return self._affine(self._c, self.x, y)

    def finite(self) -> NDArray[np.bool_]:
        """(N,): lanes whose state is finite."""
        out: NDArray[np.bool_] = np.asarray(np.isfinite(self.x).all(axis=0))
        return out

    def _schedule(self) -> Array:
        """Each lane's matrices at its speed: the segment's base and slope; the weights."""
        nodes = self.nodes
        if nodes.size == 1:
            if self._seg[0] < 0:
                self._base[...] = self._table[0]
                self._seg[:] = 0
            return np.zeros(self.lanes)
        with np.errstate(invalid="ignore"):
            u = self.x[self._i_speed]
            u = np.where(np.isfinite(u), np.clip(u, nodes[0], nodes[-1]), nodes[0])
        seg = np.minimum(np.searchsorted(nodes, u, side="right") - 1, nodes.size - 2)
        moved = np.flatnonzero(seg != self._seg)
        if moved.size:
            s = seg[moved]
            lo = self._table[s, :, :, moved]          # (moved, n, n + m)
            self._base[:, :, moved] = lo.transpose(1, 2, 0)
            self._slope[:, :, moved] = (self._table[s + 1, :, :, moved] - lo).transpose(1, 2, 0)
            self._seg[moved] = s
        w: Array = (u - nodes[seg]) / (nodes[seg + 1] - nodes[seg])
        return w

    def advance(self, u: Array) -> None:
        """``x+ = [Phi Gamma](speed) [x; u]`` per lane, the inputs held over the period."""
        n = self.n
        with np.errstate(all="ignore"):
            w = self._schedule()
            z = self._z
            z[:n] = self.x
            z[n:] = u
            if self.nodes.size == 1:
                self._affine(self._base, z, self._a)
            elif self._blend is not None:
                self._blend(self._base, self._slope, w, z, self._a)
            else:
                numpy_blend(self._affine, self._base, self._slope, w, z, self._a, self._b)
            self.x, self._a = self._a, self.x

    def step_of(self, x: Array, u: Array, idx: NDArray[np.intp]) -> Array:
        """The step of the lanes ``idx`` from states ``x`` (n, N) with their inputs ``u``.

        What :meth:`advance` computes for those lanes (the same bits: each lane's sums are
        its own), without changing the plant's state: (n, len(idx)).
        """
        saved = self.x
        self.x = x
        try:
            with np.errstate(all="ignore"):
                w = self._schedule()
        finally:
            self.x = saved
        z = np.ascontiguousarray(np.concatenate([x[:, idx], u], axis=0))
        out = np.empty((self.n, idx.size))
        base = np.ascontiguousarray(self._base[:, :, idx])
        with np.errstate(all="ignore"):
            if self.nodes.size == 1:
                self._affine(base, z, out)
                return out
            slope = np.ascontiguousarray(self._slope[:, :, idx])
            wi = np.ascontiguousarray(w[idx])
            if self._blend is not None:
                self._blend(base, slope, wi, z, out)
            else:
                numpy_blend(self._affine, base, slope, wi, z, out, np.empty_like(out))
        return out
