"""The generated C in the report's loops: every perturbed plant a lane of one batch.

The robustness study's time responses (the unit step and the doublet of every reference, on
every corner and every Monte Carlo plant) run with the variant's generated C in the loop
(:func:`cdmgen.verify.batch.run`: one call of the C per time step for every lane, float64
plants), and every lane is compared bit for bit with the batch reference at every step.
:class:`CTally` keeps count of what ran and of any lane that differed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..build import BuildResult, plant_indices
from ..verify import load_generated
from ..verify.batch import run
from ..verify.compile import CModule
from ..verify.lanes import LaneInputs, LanePlants

Array = NDArray[np.float64]

#: At most this many lanes' descriptions are kept (the count is exact).
KEEP = 5


@dataclass
class CTally:
    """What ran with the generated C, and whether every lane was bit-exact.

    Attributes
    ----------
    plants, corners : int
        Monte Carlo plants and corner plants run with the C (counted by the caller).
    lanes : int
        Closed-loop runs with the C (plants x runs per plant).
    steps : int
        Controller steps run with the C (each one compared with the reference).
    seconds : float
        Wall time of those runs [s].
    mismatched : int
        Lanes whose C and reference differed at some step.
    examples : list of str
        Where the first few of them differed (lane, step, value, bits).
    """

    plants: int = 0
    corners: int = 0
    lanes: int = 0
    steps: int = 0
    seconds: float = 0.0
    mismatched: int = 0
    examples: list[str] = field(default_factory=list)

    @property
    def bit_exact(self) -> bool:
        """Something ran and every lane was bit-exact."""
        return self.lanes > 0 and self.mismatched == 0

    @property
    def steps_per_s(self) -> float:
        """Controller steps per second with the C in the loop and bit-for-bit checking."""
        return self.steps / self.seconds if self.seconds > 0 else float("nan")

    def verdict(self) -> str:
        """``every lane was bit-exact ...`` or how many lanes differ and where, first."""
        if self.bit_exact:
            return "every lane was bit-exact against the batch reference"
        return (f"{self.mismatched} of {self.lanes:,} lanes DIFFER from the batch reference "
                f"(first: {'; '.join(self.examples)})")


class CLoop:
    """A variant's generated C, compiled and loaded, for batches of perturbed plants.

    Parameters
    ----------
    res : BuildResult
        The variant's build (its C is compiled from the in-memory files).
    work : Path
        Scratch directory for the build (alive as long as this object is used).
    """

    def __init__(self, res: BuildResult, work: Path) -> None:
        self.res = res
        self.ir = res.ir
        self.mod: CModule = load_generated(res, None, work)[0]
        u_idx, y_idx = plant_indices(res.design, res.controller)
        self.u_index, self.y_index = tuple(u_idx), tuple(y_idx)
        _a, _b, self.c, self.d = res.design.plant.matrices()
        self.delay = res.config.discretization.computation_delay
        self.tally = CTally()

    def responses(self, phi: Array, gam: Array, runs: Sequence[tuple[Array, Array]],
                  output: int, on_progress: Callable[[int], None] | None = None
                  ) -> list[Array]:
        """Run every plant under every ``(ref, dist)`` with the C; one output recorded.

        Parameters
        ----------
        phi, gam : ndarray
            ZOH plants, (N, n, n) and (N, n, m).
        runs : sequence of (ndarray, ndarray)
            Reference (steps, nr) and disturbance (steps, m) of each run (same length).
        output : int
            Plant output recorded.
        on_progress : callable, optional
            Receives lane-steps done.

        Returns
        -------
        list of ndarray
            Per run, the recorded output (N, steps) (a plant-major view of time-major
            storage).
        """
        n, r = phi.shape[0], len(runs)
        plants = LanePlants(np.tile(phi, (r, 1, 1)), np.tile(gam, (r, 1, 1)), self.c, self.d)
        inp = LaneInputs(np.stack([a for a, _ in runs], axis=2),
                         np.stack([b for _, b in runs], axis=2))
        br = run(self.ir, plants, inp, self.u_index, self.y_index, self.delay, mod=self.mod,
                 record=[output], record_cmd=False, on_progress=on_progress)
        t = self.tally
        t.lanes += br.lanes
        t.steps += br.controller_steps()
        t.seconds += br.seconds
        if not br.compared:
            raise AssertionError("the batch ran without the reference")  # never: run() is told
        bad = br.mismatched
        t.mismatched += int(bad.size)
        for lane in bad[:max(0, KEEP - len(t.examples))]:
            t.examples.append(br.describe(int(lane)))
        y = br.y[:, 0, :]
        # views of the time-major records (no transposed copy of steps x lanes values)
        return [y[:, i * n:(i + 1) * n].T for i in range(r)]
