"""The search of ``cdmgen tune``: CMA-ES in the knob cube, successive halving over degrees.

Every structure (a choice of controller degrees for each loop) has its own CMA-ES
(Hansen's (mu/mu_w, lambda) evolution strategy with covariance adaptation, in
``[0, 1]^D``, points outside mirrored back in). All structures start from the configured
values; after each round the worse half of them is dropped and the survivors get twice the
evaluations (successive halving), until one remains or the budget is spent.

Deterministic: every random number is drawn in this process from one generator seeded by
the user's seed, in a fixed order; the points of a generation are evaluated in a pool of
worker processes and the results come back in the order of the points, so the scheduling
cannot change what is found. The budget is a number of evaluations.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

Key = tuple[bool, float]
Evaluate = Callable[[list[tuple[np.ndarray, tuple[int, ...]]]], list[Key]]


def mirror(x: np.ndarray) -> np.ndarray:
    """Fold a point back into ``[0, 1]`` in every coordinate (reflection at the faces)."""
    y = np.mod(x, 2.0)
    return np.asarray(np.where(y > 1.0, 2.0 - y, y), dtype=float)


class CMA:
    """A (mu/mu_w, lambda) CMA-ES (Hansen, "The CMA Evolution Strategy: A Tutorial").

    Parameters
    ----------
    x0 : ndarray
        Start mean in ``[0, 1]^D``.
    sigma : float
        Start step size (in the cube's units).
    lam : int
        Population size.
    """

    def __init__(self, x0: np.ndarray, sigma: float, lam: int) -> None:
        n = len(x0)
        self.n = n
        self.lam = lam
        self.mu = lam // 2
        w = math.log(self.mu + 0.5) - np.log(np.arange(1, self.mu + 1))
        self.w = w / w.sum()
        self.mueff = 1.0 / float(np.sum(self.w ** 2))
        self.cc = (4 + self.mueff / n) / (n + 4 + 2 * self.mueff / n)
        self.cs = (self.mueff + 2) / (n + self.mueff + 5)
        self.c1 = 2 / ((n + 1.3) ** 2 + self.mueff)
        self.cmu = min(1 - self.c1, 2 * (self.mueff - 2 + 1 / self.mueff)
                       / ((n + 2) ** 2 + self.mueff))
        self.damps = 1 + 2 * max(0.0, math.sqrt((self.mueff - 1) / (n + 1)) - 1) + self.cs
        self.chin = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
        self.mean = np.array(x0, dtype=float)
        self.sigma = sigma
        self.c = np.eye(n)
        self.b = np.eye(n)
        self.d = np.ones(n)
        self.pc = np.zeros(n)
        self.ps = np.zeros(n)
        self.gen = 0

    def ask(self, rng: np.random.Generator) -> np.ndarray:
        """``lam`` new points (rows), in the cube."""
        z = rng.standard_normal((self.lam, self.n))
        y = z @ (self.b * self.d).T
        return mirror(self.mean + self.sigma * y)

    def tell(self, xs: np.ndarray, order: Sequence[int]) -> None:
        """Update from the points ranked best first (``order`` indexes ``xs``)."""
        n = self.n
        old = self.mean
        sel = xs[list(order[:self.mu])]
        self.mean = self.w @ sel
        y = (self.mean - old) / self.sigma
        cinv = self.b @ np.diag(1 / self.d) @ self.b.T
        self.ps = (1 - self.cs) * self.ps + math.sqrt(self.cs * (2 - self.cs) * self.mueff) \
            * (cinv @ y)
        self.gen += 1
        hs = (np.linalg.norm(self.ps) / math.sqrt(1 - (1 - self.cs) ** (2 * self.gen))
              / self.chin) < 1.4 + 2 / (n + 1)
        self.pc = (1 - self.cc) * self.pc + hs * math.sqrt(self.cc * (2 - self.cc) *
                                                           self.mueff) * y
        ys = (sel - old) / self.sigma
        rank_mu = (ys.T * self.w) @ ys
        self.c = ((1 - self.c1 - self.cmu) * self.c
                  + self.c1 * (np.outer(self.pc, self.pc)
                               + (1 - hs) * self.cc * (2 - self.cc) * self.c)
                  + self.cmu * rank_mu)
        self.sigma *= math.exp((self.cs / self.damps) * (np.linalg.norm(self.ps) / self.chin
                                                         - 1))
        self.sigma = min(self.sigma, 0.5)
        self.c = np.triu(self.c) + np.triu(self.c, 1).T
        dd, self.b = np.linalg.eigh(self.c)
        self.d = np.sqrt(np.maximum(dd, 1e-20))


@dataclass
class Track:
    """One structure's search: its CMA, its best point and key."""

    struct: tuple[int, ...]
    cma: CMA | None
    best_x: np.ndarray
    best: Key = (False, -math.inf)
    evals: int = 0
    seen: list[tuple[Key, int, np.ndarray]] = field(default_factory=list)


@dataclass(frozen=True)
class Found:
    """The outcome of a search.

    Attributes
    ----------
    ranked : list of (Key, ndarray, tuple of int)
        The best points found (best first, distinct), with their keys and structures.
    evaluations : int
        Points evaluated.
    """

    ranked: list[tuple[Key, np.ndarray, tuple[int, ...]]]
    evaluations: int


def _order(keys: Sequence[Key]) -> list[int]:
    """Indices best first; ties by index (the earlier point wins)."""
    return sorted(range(len(keys)), key=lambda i: (not keys[i][0], -keys[i][1], i))


def search(x0: np.ndarray, structures: Sequence[tuple[int, ...]], start_struct: tuple[int, ...],
           evaluate: Evaluate, budget: int, seed: int, keep: int = 5,
           advance: Callable[[int], None] | None = None) -> Found:
    """Search the knob cube and the structures for the best point.

    Parameters
    ----------
    x0 : ndarray
        The configured values in the cube.
    structures : sequence of tuple of int
        Every allowed choice of degrees.
    start_struct : tuple of int
        The configured degrees.
    evaluate : callable
        Ranking keys of a list of ``(x, structure)`` points, in order.
    budget : int
        Evaluations in all (at least 1).
    seed : int
        The random generator's seed.
    keep : int
        How many of the best points to return.
    advance : callable, optional
        Called with the number of points just evaluated (a progress bar).

    Returns
    -------
    Found
        The best points.
    """
    rng = np.random.default_rng(seed)
    n = len(x0)
    lam = max(8, 4 + int(3 * math.log(max(n, 1)))) if n else 1
    lam += lam % 2
    tracks = [Track(s, CMA(x0, 0.15, lam) if n else None, x0.copy()) for s in structures]
    tracks.sort(key=lambda t: t.struct != start_struct)  # the configured degrees first
    used = 0
    archive: list[tuple[Key, int, np.ndarray, tuple[int, ...]]] = []

    def run(points: list[tuple[np.ndarray, tuple[int, ...]]]) -> list[Key]:
        nonlocal used
        keys = evaluate(points)
        for (x, s), k in zip(points, keys, strict=True):
            archive.append((k, used, x, s))
            used += 1
        if advance is not None:
            advance(len(points))
        return keys

    # the configured point of every structure first
    first = run([(x0.copy(), t.struct) for t in tracks][:budget])
    for t, k in zip(tracks, first, strict=False):
        t.best, t.evals = k, 1
    alive = list(tracks)
    rounds = max(1, math.ceil(math.log2(len(alive)))) if len(alive) > 1 else 1
    # per-structure evaluations in round r: b * 2^r, with sum_r alive_r * b * 2^r ~ budget
    share = sum(math.ceil(len(alive) / 2 ** r) * 2 ** r for r in range(rounds + 1))
    base = max(lam, (budget - used) // max(share, 1))
    r = 0
    while used < budget and alive and n:
        quota = base * 2 ** r
        last = r >= rounds or len(alive) == 1
        spent = {id(t): 0 for t in alive}
        while used < budget and any(spent[id(t)] < quota or last for t in alive):
            batch: list[tuple[np.ndarray, tuple[int, ...]]] = []
            owners: list[tuple[Track, np.ndarray]] = []
            for t in alive:
                if not last and spent[id(t)] >= quota:
                    continue
                assert t.cma is not None
                xs = t.cma.ask(rng)
                owners.append((t, xs))
                batch.extend((x, t.struct) for x in xs)
            room = budget - used
            if room < len(batch):
                batch = batch[:room]
            keys = run(batch)
            o = 0
            for t, xs in owners:
                ks = keys[o:o + len(xs)]
                o += len(xs)
                if len(ks) < len(xs):
                    break
                order = _order(ks)
                assert t.cma is not None
                t.cma.tell(xs, order)
                spent[id(t)] += len(xs)
                t.evals += len(xs)
                if _better(ks[order[0]], t.best):
                    t.best, t.best_x = ks[order[0]], xs[order[0]].copy()
            if last and used >= budget:
                break
        if last:
            break
        keep_n = max(1, len(alive) // 2)
        alive = sorted(alive, key=lambda t: (not t.best[0], -t.best[1],
                                             tracks.index(t)))[:keep_n]
        r += 1
    ranked: list[tuple[Key, np.ndarray, tuple[int, ...]]] = []
    for k, _i, x, s in sorted(archive, key=lambda a: (not a[0][0], -a[0][1], a[1])):
        if k == (False, -math.inf):
            continue
        if any(s == s2 and np.allclose(x, x2, atol=1e-9) for _k, x2, s2 in ranked):
            continue
        ranked.append((k, x, s))
        if len(ranked) >= keep:
            break
    return Found(ranked=ranked, evaluations=used)


def _better(a: Key, b: Key) -> bool:
    return (a[0], a[1]) > (b[0], b[1])


# --------------------------------------------------------------------------- the pool

_WORKER: Callable[[tuple[np.ndarray, tuple[int, ...]]], Key] | None = None


def _init(fn: Callable[[tuple[np.ndarray, tuple[int, ...]]], Key]) -> None:
    global _WORKER
    _WORKER = fn


def _call(point: tuple[np.ndarray, tuple[int, ...]]) -> Key:
    assert _WORKER is not None
    return _WORKER(point)


class Pool:
    """Evaluate points in ``workers`` processes (or in this one), results in order.

    Parameters
    ----------
    fn : callable
        The ranking key of one point; must be picklable for a start method other than fork.
    workers : int
        Processes (1: evaluate here).
    """

    def __init__(self, fn: Callable[[tuple[np.ndarray, tuple[int, ...]]], Key],
                 workers: int) -> None:
        self.fn = fn
        self.workers = workers
        self.ex: ProcessPoolExecutor | None = None
        if workers > 1:
            import multiprocessing as mp

            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            self.ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                          initializer=_init, initargs=(fn,))

    def __call__(self, points: list[tuple[np.ndarray, tuple[int, ...]]]) -> list[Key]:
        """The keys of ``points``, in their order."""
        if self.ex is None or len(points) < 2:
            return [self.fn(p) for p in points]
        chunk = max(1, len(points) // (2 * self.workers))
        return list(self.ex.map(_call, points, chunksize=chunk))

    def close(self) -> None:
        """Stop the workers."""
        if self.ex is not None:
            self.ex.shutdown(wait=True, cancel_futures=True)
            self.ex = None
