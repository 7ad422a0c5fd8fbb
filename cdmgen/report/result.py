"""What :func:`cdmgen.report.make_report` returns: :class:`Report`, the figures and the files."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..codegen.writer import write_tree
from ..verify.coupled import CoupledCheck
from ..wcet.result import WcetResult
from .faults import Faults
from .perturb import Study
from .study import Nominal, Robust
from .variants import Variant
from .verdict import Verdict

Array = NDArray[np.float64]

MARKER_TEXT = ("This directory is written by `cdmgen report`; every report replaces its "
               "contents as a whole.\n")


@dataclass
class Report:
    """Everything a report produced.

    Attributes
    ----------
    name : str
        The configuration's name.
    variants : list of Variant
        The compared designs (the configuration first).
    nominals : list of Nominal
        Their nominal runs.
    robust : list of Robust or None
        Their robustness studies (None: no perturbed parameter).
    study : Study
        The perturbation plan.
    figures : dict
        Variant label / metric key -> value (what the tables print).
    files : dict
        File name -> content (``index.html``, ``summary.md``, PNGs).
    plotted : dict
        PNG name -> {line label: y data} of every labelled line.
    cycles : dict
        Variant label -> cycles per step (max) when measured.
    verdicts : dict
        ``c_loop``; ``best`` and ``winners`` sentences only when two or more designs are
        compared; ``pitch_rate`` only when a theta and a q design of the R-50 are compared
        (the seed paper's claim).
    faults : list of Faults or None
        Each variant's fault figures (None: not computed).
    wcet : dict
        Variant label -> its worst-case measurement (None: it failed) when ``--wcet`` ran.
    coupled : list of CoupledCheck or None
        Each variant on its vehicle's coupled model (None: not a built-in vehicle).
    panel : list of Verdict
        Each variant's verdict (the panel at the top of the page).
    """

    name: str
    variants: list[Variant]
    nominals: list[Nominal]
    robust: list[Robust | None]
    study: Study
    figures: dict[str, dict[str, float]]
    files: dict[str, bytes] = field(default_factory=dict)
    plotted: dict[str, dict[str, Array]] = field(default_factory=dict)
    cycles: dict[str, float | None] = field(default_factory=dict)
    verdicts: dict[str, str] = field(default_factory=dict)
    faults: list[Faults | None] = field(default_factory=list)
    wcet: dict[str, WcetResult | None] = field(default_factory=dict)
    coupled: list[CoupledCheck | None] = field(default_factory=list)
    panel: list[Verdict] = field(default_factory=list)

    @property
    def loops(self) -> int:
        """Number of loops (references) of the main design."""
        return len(self.nominals[0].loops)

    def write(self, directory: str | Path, force: bool = False) -> Path:
        """Write the report's files into ``directory`` as a whole (see ``write_report``).

        Returns
        -------
        Path
            The directory.
        """
        out = Path(directory)
        write_report(self.files, out, force=force)
        return out


def write_report(files: Mapping[str, bytes], out: Path, force: bool = False,
                 _fail: Callable[[], None] | None = None) -> None:
    """Write the report's files into ``out`` as a whole (the build's atomic writer).

    Parameters
    ----------
    files : mapping
        Plain file name -> bytes.
    out : Path
        Target directory (created with its parents).
    force : bool
        Replace a non-empty directory that cdmgen did not write.
    """
    write_tree(files, out, force, _fail=_fail, marker_text=MARKER_TEXT)


__all__ = ["MARKER_TEXT", "Report", "write_report"]
