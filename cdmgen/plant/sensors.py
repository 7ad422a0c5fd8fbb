"""Sensors: delay, bias, seeded noise and quantisation of measured signals, over lanes.

A measurement of a signal ``y`` at frame ``k`` is::

    quantum * round((y[k - n] + bias + noise_std * e[k]) / quantum)

with ``n = delay / T`` whole frames (a delay must be a whole number of controller periods:
the plant is sampled once per frame), ``e`` a standard normal sequence of the lane's seed,
and ``round`` half to even (numpy's); no quantum: no rounding. Before ``n`` frames have
passed the delayed value is the first sample's (the vehicle sat at trim before the run).

Each lane draws its noise from its own generator (PCG64 seeded by ``(seed, lane_seed)``) in
chunks of :data:`CHUNK` frames: a lane's noise is the same whatever the batch it rides in,
and the C flight and the reference flight of a seed see the same noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
CHUNK = 128  # frames drawn per refill (the stream does not depend on it)


@dataclass(frozen=True)
class Sensor:
    """One sensor model.

    Attributes
    ----------
    delay : int
        Whole frames of transport delay.
    noise_std : float
        Standard deviation of the additive white noise [signal units].
    bias : float
        Constant offset [signal units].
    quantum : float
        Resolution [signal units]; 0: none.
    """

    delay: int = 0
    noise_std: float = 0.0
    bias: float = 0.0
    quantum: float = 0.0


class SensorBank:
    """Sensors on k measured signals over lanes.

    Parameters
    ----------
    sensors : sequence of Sensor
        One per measured signal (an ideal one where the config gives none).
    seed : int
        Seed of the noise.
    lane_seeds : sequence of int
        One per lane (its own noise stream).
    """

    def __init__(self, sensors: Sequence[Sensor], seed: int, lane_seeds: Sequence[int]
                 ) -> None:
        self.sensors = tuple(sensors)
        k = len(self.sensors)
        self.lanes = len(lane_seeds)
        self.depth = max((s.delay for s in self.sensors), default=0)
        self.delay = np.array([s.delay for s in self.sensors], dtype=np.int64)
        self.std = np.array([[s.noise_std] for s in self.sensors])
        self.bias = np.array([[s.bias] for s in self.sensors])
        self.quantum = np.array([[s.quantum] for s in self.sensors])
        self.q_on = self.quantum[:, 0] > 0
        self.noisy = bool(np.any(self.std != 0))
        self._rngs = [np.random.default_rng([int(seed), int(ls)]) for ls in lane_seeds]
        # lane-major: each lane's draw is one contiguous write (the same values as any layout)
        self._chunk = np.zeros((self.lanes, CHUNK, k))
        self._at = CHUNK
        self._hist: Array | None = None      # (depth + 1, k, lanes) ring of true values
        self._k = 0

    def _noise(self) -> Array:
        if self._at == CHUNK:
            for i, rng in enumerate(self._rngs):
                self._chunk[i] = rng.standard_normal((CHUNK, len(self.sensors)))
            self._at = 0
        e = self._chunk[:, self._at].T
        self._at += 1
        res: Array = e
        return res

    def measure(self, y: Array) -> Array:
        """The measurements of one frame from the true values ``y`` (k, lanes)."""
        if self._hist is None:
            self._hist = np.repeat(y[None], self.depth + 1, axis=0)
        d1 = self.depth + 1
        self._hist[self._k % d1] = y
        rows = np.arange(len(self.sensors))
        out = self._hist[(self._k - self.delay) % d1, rows] if self.depth else y.copy()
        if self._k < self.depth:   # before n frames: the first sample
            early = self.delay > self._k
            out[early] = self._hist[0, rows[early]]
        self._k += 1
        out = out + self.bias
        if self.noisy:
            out = out + self.std * self._noise()
        if np.any(self.q_on):
            q = self.quantum[self.q_on]
            out[self.q_on] = q * np.round(out[self.q_on] / q)
        res: Array = out
        return res
