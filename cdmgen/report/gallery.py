"""The manual's examples gallery: one page per bundled example, from its committed build.

Everything a page shows is read, when the manual is built (``make docs``), from two files
that the repository already keeps current: the example's YAML (its header comment says what
it shows) and its committed ``generated/<name>/manifest.json`` (``tests/test_generated.py``
fails when that is stale). Nothing is designed or built again, so the gallery costs a few
seconds and cannot disagree with the committed C:

- the key figures (plant, signals, limits, each loop's design figures, the sampled-data
  check, the IR hash) are the manifest's;
- the coefficient diagram of each loop is drawn from the manifest's design record
  (closed-loop coefficients, stability indices and limits, tau, the scaled target);
- the step responses are those of the sampled-data loop the C runs: the ZOH plant of the
  config's plant section and the controller's discrete matrices as the target type rounds
  them (the manifest's ``discrete``), in float64, without the limits (a step the limits would
  cut is scaled down to one they do not, and the caption says so).

Figures are cached by a digest of what they are drawn from (the manifest, the config, this
module and :mod:`cdmgen.plots`), so an unchanged example is not drawn again.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from .. import plots
from ..codegen.discretize import zoh_plant
from ..codegen.sizing import round_down, round_up
from ..config import load_config
from ..config.core import Config
from ..design.margins import disk_gain_db, disk_phase_deg
from ..plant import build as build_plant

Array = NDArray[np.float64]
Json = dict[str, Any]

_SOURCES = (Path(__file__), Path(plots.__file__))


# --------------------------------------------------------------------------- the text


def header(yaml_text: str) -> str:
    """The leading comment block of an example as Markdown: what the example shows.

    Parameters
    ----------
    yaml_text : str
        The example's YAML source.

    Returns
    -------
    str
        Paragraphs (a blank comment line separates them); a paragraph with indented lines
        (a table or a list laid out in the comment) is kept as a literal block, and the
        characters Markdown would read as markup outside backquotes are escaped.
    """
    lines: list[str] = []
    for line in yaml_text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line[1:].removeprefix(" "))
    paras: list[list[str]] = [[]]
    for line in lines:
        if line.strip():
            paras[-1].append(line)
        elif paras[-1]:
            paras.append([])
    out = []
    for p in (q for q in paras if q):
        if any(line.startswith("  ") for line in p):
            out.append("```text\n" + "\n".join(p) + "\n```")
        else:
            out.append(_escape(" ".join(s.strip() for s in p)))
    return "\n\n".join(out)


_ACTIVE = re.compile(r"([\\*_\[\]<>|#$~])")


def _escape(text: str) -> str:
    """Markdown's active characters escaped outside backquoted code spans."""
    parts = text.split("`")
    for i in range(0, len(parts), 2):
        parts[i] = _ACTIVE.sub(r"\\\1", parts[i])
    return "`".join(parts)


def _g(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _db(x: float | None) -> str:
    return "inf" if x is None else f"{x:+.1f} dB"


def gain_interval(gi: Json) -> str:
    """A design's stable loop-gain interval in words: ``(0.199, inf) = (-14.0 dB, inf)``."""
    lo, hi = gi.get("low"), gi.get("high")
    lo_t = _g(lo, 3) if lo is not None else "0"
    hi_t = _g(hi, 3) if hi is not None else "inf"
    low_db = gi.get("lower_margin_db")
    return (f"({lo_t}, {hi_t}) = ({_db(low_db) if low_db is not None else '-inf'}, "
            f"{_db(gi.get('upper_margin_db'))})")


def loop_records(design: Json) -> list[Json]:
    """The design record of every loop, in closing order (one for a single design)."""
    loops = design.get("loops")
    return list(loops) if loops else [design]


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def loops_table(design: Json) -> list[str]:
    """Markdown table: each loop's command, reference, method, tau and design figures.

    With several loops, each row is that loop's break point with the earlier loops closed
    and the later ones open (successive closure): only the last row is the whole loop's, and
    an earlier partial loop may be unstable on an open-loop unstable vehicle. A loop designed
    on a subsystem also shows that subsystem's own least damping.
    """
    recs = loop_records(design)
    sub = any(d.get("subsystem") for d in recs)
    head = ["loop", "command -> tracks", "method", "tau [s]", "least damping",
            "phase margin", "delay margin", "stable loop gain",
            "unit step: rise, settling 2 %, overshoot"]
    if sub:
        head.insert(5, "on its subsystem")
    out = [_row(head), _row(["---"] * len(head))]
    for k, d in enumerate(recs):
        m = d.get("margins") or {}
        pm = m.get("phase_margin_deg")
        pm_t = "-" if pm is None else f"{pm:.1f} deg at {m.get('crossover_rad_s', 0):.3g} rad/s"
        st = d.get("step") or {}
        step = (f"{_g(st.get('rise_time_s'))} s, {_g(st.get('settling_time_s'))} s, "
                f"{_g(st.get('overshoot_pct'))} %") if st.get("settling_time_s") else "-"
        damp = (_g(d.get("least_damping")) if d.get("stable") else
                "unstable" + (" (the later loops open)" if k < len(recs) - 1 else ""))
        cells = [str(k), f"{m.get('break_point', '-')} -> {d.get('reference') or '-'}",
                 str(d.get("method", "-")), _g(d.get("tau"), 4), damp, pm_t,
                 f"{_g(m.get('delay_margin_s'), 3)} s",
                 gain_interval(d.get("gain_interval") or {}), step]
        if sub:
            ss = d.get("subsystem") or {}
            cells.insert(5, (f"{_g(ss.get('least_damping'))} on "
                             f"[{', '.join(ss.get('states', []))}]") if ss else "-")
        out.append(_row(cells))
    return out


def _interval_db(lo: float | None, hi: float | None) -> str:
    return (f"{'-inf' if lo is None else _g(lo)} .. "
            f"{'+inf' if hi is None else '+' + _g(hi)} dB")


def _disk(alpha: float | None) -> str:
    if alpha is None:
        return "-"
    g = disk_gain_db(alpha)
    gain = "inf" if g is None else _g(g)
    return f"{_g(alpha)} (+/-{gain} dB, +/-{_g(disk_phase_deg(alpha))} deg)"


def _seconds(x: float | None) -> str:
    return "unbounded" if x is None else f"{_g(x)} s"


def _degrees(x: float | None) -> str:
    return "unbounded" if x is None else f"{_g(x)} deg"


def margins_table(design: Json) -> list[str]:
    """Markdown table: the finished vehicle's margins at every plant input, nominal and worst.

    From the design record's ``margins`` (every other loop closed, the continuous loop): per
    command the stable gain interval, the phase and delay margins and the balanced disk
    margin, then the same on the worst perturbation corner, and a row for the multi-loop
    input disk margin (all inputs at once). Empty when the record has no margins.
    """
    mg = design.get("margins") or {}
    inputs = mg.get("inputs") or {}
    if not inputs:
        return []
    worst = mg.get("corners") or {}
    n = worst.get("count", 0)
    head = ["break", "gain interval", "phase", "delay", "disk margin",
            f"worst of {n} corners: gain interval", "phase", "delay", "disk margin"]
    out = [_row(head), _row(["---"] * len(head))]
    for name, b in inputs.items():
        w = (worst.get("inputs") or {}).get(name)
        cells = [f"`{name}`", _interval_db(*b["gain_db"]), _degrees(b["phase_deg"]),
                 _seconds(b["delay_s"]), _disk(b["disk_alpha"])]
        cells += ([_interval_db(*w["gain_db"]), _degrees(w["phase_deg"]),
                   _seconds(w["delay_s"]), _disk(w["disk_alpha"])] if w else ["-"] * 4)
        out.append(_row(cells))
    if len(inputs) > 1:
        out.append(_row(["all inputs at once", "", "", "", _disk(mg.get("multiloop_disk_alpha")),
                         "", "", "", _disk(worst.get("multiloop_disk_alpha")) if n else "-"]))
    return out


def requirements_lines(req: Json | None) -> list[str]:
    """The requirements' outcome in words: met or not, and each one missed by how much."""
    if not req:
        return []
    results = req.get("results") or []
    if not req.get("requirements") and not results:
        return ["No requirement in force for this design ([the margins page]"
                "(../guide/margins.md) says when the defaults apply)."]
    bad = [r for r in results if not r.get("met")]
    where = f" on the {req['loop']} loop" if req.get("loop") else ""
    head = (f"Requirements{where}: {'every one met' if req.get('met') else 'NOT met'} "
            f"({len(results)} checks, {len(bad)} missed).")
    lines = [head]
    for r in bad:
        lines.append(f"- missed: `{r['key']}` at `{r['where']}` ({r['scope']}"
                     + (f", {r['corner']}" if r.get("corner") else "")
                     + f"): {r['figure']} against {r['value']}, short by {_g(r.get('by'))}")
    return lines


def figures_table(name: str, m: Json, cfg: Config) -> list[str]:
    """The example's key figures, all from its manifest (and the config's file name)."""
    sig = m["signals"]
    lim = m.get("limits") or {}
    cmds = ", ".join(f"{c} in [{lim[c][0]:g}, {lim[c][1]:g}]" if c in lim else f"{c} (unlimited)"
                     for c in sig["cmd"])
    rows = [("configuration", f"`examples/{name}.yaml`"),
            ("generated C", f"`generated/{name}/` ({m['dtype']}, T = {m['sample_time']:g} s, "
                            f"anti-windup {m.get('anti_windup', '-')}, NaN policy "
                            f"{m.get('nan_policy', '-')})"),
            ("references", ", ".join(sig["ref"])),
            ("measurements", ", ".join(sig["meas"])),
            ("commands", cmds)]
    if "supervisor" not in m:
        d = m["design"]
        sd = m["sampled_data"]
        rows += [
            ("plant", str(d["plant"]["description"])),
            ("controller states", f"{len(m.get('state_labels', []))}"
                                  + (f" ({', '.join(m['state_labels'])})"
                                     if len(m.get("state_labels", [])) <= 6 else "")),
            ("closed loop", f"{'stable' if d.get('stable') else 'NOT stable'}, least damping "
                            f"{_g(d.get('least_damping'))} (continuous)"),
            ("sampled-data loop", f"{'stable' if sd.get('stable') else 'NOT stable'}: spectral "
                                  f"radius {sd['spectral_radius']:.6g}, least damping "
                                  f"{_g(sd.get('least_damping'))} at T = {m['sample_time']:g} s"
                                  + (", with a one-frame computation delay"
                                     if sd.get("computation_delay") else "")),
            ("DC gain", f"{_g(d.get('dc_gain'), 4)} ({d.get('reference', '-')}, the last loop)"
             if d.get("loops") else f"{_g(d.get('dc_gain'), 4)}"),
        ]
    rows += [("design warnings", f"{len(m.get('warnings', []))}"),
             ("IR sha256", f"`{m['ir_sha256'][:16]}...`")]
    out = [_row(["", "from `manifest.json`"]), _row(["---", "---"])]
    out += [_row([a, b]) for a, b in rows]
    return out


# --------------------------------------------------------------------------- the figures


@dataclass(frozen=True)
class StepRun:
    """The sampled-data loop's response to a step in one reference.

    Attributes
    ----------
    reference : str
        The reference stepped (the others at zero).
    amplitude : float
        The step's size [reference units].
    t : ndarray
        Sample times [s].
    outputs : dict of str to ndarray
        The tracked outputs, by name.
    commands : dict of str to ndarray
        The commands, by name.
    scaled : bool
        True when the unit step was scaled down so that no command passes its limit.
    """

    reference: str
    amplitude: float
    t: Array
    outputs: dict[str, Array]
    commands: dict[str, Array]
    scaled: bool


def _loop_matrix(a: Array, b: Array, c: Array, d: Array, disc: Json, ts: float,
                 u_idx: Sequence[int], y_idx: Sequence[int], nr: int,
                 delay: bool) -> tuple[Array, Array, Array, Array]:
    """The sampled-data loop as one discrete system ``z+ = F z + G r``, ``(y, cmd) = H z + J r``.

    State ``z = [xp; xc; pending]`` (pending: the command of the last step, with a delay).
    The plant's feedthrough must be zero (true of every bundled example; else ValueError).
    """
    if np.any(d):
        raise ValueError("a plant with feedthrough D is not drawn by the gallery")
    phi, gam = zoh_plant(a, b, ts)
    ac, bc, cc, dc = (np.asarray(disc[k], dtype=float) for k in ("A", "B", "C", "D"))
    nxp, nxc, nu = a.shape[0], ac.shape[0], len(u_idx)
    ny = c.shape[0]
    cm = c[list(y_idx), :]                       # measured outputs from xp
    bu = gam[:, list(u_idx)]                     # plant input columns driven by commands
    br, by = bc[:, :nr], bc[:, nr:]
    dr, dy = dc[:, :nr], dc[:, nr:]
    npd = nu if delay else 0
    n = nxp + nxc + npd
    f = np.zeros((n, n))
    g = np.zeros((n, nr))
    # command: cmd = Cc xc + Dr r + Dy Cm xp
    cmd_z = np.zeros((nu, n))
    cmd_z[:, :nxp] = dy @ cm
    cmd_z[:, nxp:nxp + nxc] = cc
    applied_z = cmd_z if not delay else np.zeros((nu, n))
    applied_r = dr if not delay else np.zeros((nu, nr))
    if delay:
        applied_z[:, nxp + nxc:] = np.eye(nu)
        f[nxp + nxc:, :] = cmd_z
        g[nxp + nxc:, :] = dr
    f[:nxp, :] = bu @ applied_z
    f[:nxp, :nxp] += phi
    g[:nxp, :] = bu @ applied_r
    f[nxp:nxp + nxc, :nxp] = by @ cm
    f[nxp:nxp + nxc, nxp:nxp + nxc] = ac
    g[nxp:nxp + nxc, :] = br
    h = np.zeros((ny + nu, n))
    h[:ny, :nxp] = c
    h[ny:, :] = cmd_z
    j = np.zeros((ny + nu, nr))
    j[ny:, :] = dr
    return f, g, h, j


def duration(m: Json, design: Json) -> float:
    """How long to show a step: twice the loop's settling-time scale ``W`` [s].

    ``W = max(3 tau, 4 / sigma)`` rounded up as verify's sizing rounds it
    (:func:`cdmgen.codegen.sizing.round_up`), ``sigma`` the decay rate of the slowest pole of
    the sampled-data loop, ``tau`` the largest of the loops'.
    """
    ts = float(m["sample_time"])
    radius = float(m["sampled_data"]["spectral_radius"])
    sigma = -math.log(radius) / ts if 0 < radius < 1 else 0.0
    taus = [float(d["tau"]) for d in loop_records(design) if d.get("tau")]
    w = max(3 * max(taus, default=0.0), 4 / sigma if sigma > 0 else 0.0, 50 * ts)
    return 2 * round_up(w)


def step_runs(cfg: Config, m: Json, design: Json, disc: Json, signals: Json,
              sampled: Json) -> list[StepRun]:
    """A unit step in each reference (the others at zero), the loop linear, in float64.

    Parameters
    ----------
    cfg : Config
        The example's configuration (its plant section and the computation delay).
    m : dict
        The manifest (sample time, limits).
    design, disc, signals, sampled : dict
        The controller's design record, discrete matrices (``A, B, C, D``), signals and
        sampled-data check (for a supervisor: one mode's).

    Returns
    -------
    list of StepRun
        One per reference.
    """
    plant = build_plant(cfg.plant)
    a, b, c, d = plant.matrices()
    ts = float(m["sample_time"])
    refs, meas = signals["ref"], signals["meas"]
    cmds = signals.get("cmd", m["signals"]["cmd"])  # every mode drives the same commands
    u_idx = [plant.inputs.index(x) for x in cmds]
    y_idx = [plant.outputs.index(x) for x in meas]
    f, g, h, j = _loop_matrix(a, b, c, d, disc, ts, u_idx, y_idx, len(refs),
                              cfg.discretization.computation_delay)
    n = round(duration({"sample_time": ts, "sampled_data": sampled}, design) / ts) + 1
    t = np.arange(n, dtype=np.float64) * ts
    lim = m.get("limits") or {}
    tracked = [r.removesuffix("_ref") for r in refs]
    runs = []
    for k, ref in enumerate(refs):
        z = np.zeros(f.shape[0])
        out = np.zeros((n, h.shape[0]))
        r = np.zeros(len(refs))
        r[k] = 1.0
        for i in range(n):
            out[i] = h @ z + j @ r
            z = f @ z + g @ r
        ycols = out[:, :c.shape[0]]
        ucols = out[:, c.shape[0]:]
        amp = 1.0
        for q, name in enumerate(cmds):
            if name in lim:
                peak = float(np.max(np.abs(ucols[:, q])))
                bound = min(abs(lim[name][0]), abs(lim[name][1]))
                if peak > bound > 0:
                    amp = min(amp, round_down(bound / peak))
        runs.append(StepRun(
            reference=ref, amplitude=amp, t=t,
            outputs={y: amp * ycols[:, plant.outputs.index(y)] for y in tracked
                     if y in plant.outputs},
            commands={u: amp * ucols[:, q] for q, u in enumerate(cmds)},
            scaled=amp < 1.0))
    return runs


def responses_figure(runs: Sequence[StepRun], title: str,
                     units: dict[str, str] | None = None) -> Figure:
    """Tracked outputs (top row) and commands (bottom row), one column per reference."""
    units = units or {}
    cols = len(runs)
    fig, axes = plt.subplots(2, cols, figsize=(min(4.2 * cols, 13.0), 5.2), dpi=90,
                             squeeze=False, sharex="col")
    for k, run in enumerate(runs):
        top, bot = axes[0, k], axes[1, k]
        top.plot(run.t, np.where(run.t >= 0, run.amplitude, 0.0), "k--", lw=1,
                 label=f"{run.reference} step {run.amplitude:g}")
        for q, (y, vals) in enumerate(run.outputs.items()):
            top.plot(run.t, vals, color=f"C{q}", lw=1.4, label=y)
        for q, (u, vals) in enumerate(run.commands.items()):
            bot.plot(run.t, vals, color=f"C{q}", lw=1.2, label=u)
        top.set_title(f"step in {run.reference}" + (" (scaled to stay within the limits)"
                                                     if run.scaled else ""), fontsize=9)
        unit = units.get(run.reference.removesuffix("_ref"), "")
        top.set_ylabel("tracked outputs" + (f" [{unit}]" if unit and cols == 1 else ""))
        bot.set_ylabel("commands")
        bot.set_xlabel("t [s]")
        for ax in (top, bot):
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def diagram_figure(d: Json, title: str) -> Figure:
    """The coefficient diagram of one loop's closed loop, from its design record."""
    target = None
    lam = (d.get("matching") or {}).get("lambda")
    if d.get("target") and lam:
        target = [float(lam) * float(x) for x in d["target"]]
    caption = "; ".join(s for s in (
        f"input {(d.get('margins') or {}).get('break_point', '-')}",
        f"requested gamma = {d['requested_gammas']}" if d.get("requested_gammas") else "",
        f"least damping {d['least_damping']:.3f}" if d.get("least_damping") is not None else "",
    ) if s)
    return plots.coefficient_diagram_figure(
        [float(x) for x in d["closed_loop"]], list(d.get("gammas") or []),
        list(d.get("gamma_limits") or []), d.get("tau"), title, target, caption)


def _digest(*texts: bytes) -> str:
    h = hashlib.sha256()
    for t in texts:
        h.update(hashlib.sha256(t).digest())
    for src in _SOURCES:
        h.update(hashlib.sha256(src.read_bytes()).digest())
    return h.hexdigest()[:16]


def _save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
    tmp.replace(path)


# --------------------------------------------------------------------------- the pages


@dataclass(frozen=True)
class Controller:
    """One controller the page draws: a single example's, or one supervisor mode's."""

    label: str
    config: Config
    design: Json
    discrete: Json
    signals: Json
    sampled: Json
    requirements: Json | None = None


def _controllers(cfg: Config, m: Json) -> list[Controller]:
    if cfg.supervisor is None:
        return [Controller("", cfg, m["design"], m["discrete"], m["signals"],
                           m["sampled_data"], m.get("requirements"))]
    out = []
    designs = m.get("design") or {}
    for mode in cfg.supervisor.modes:
        mc = m["mode_controllers"][mode.name]
        out.append(Controller(mode.name, mode.config, designs.get(mode.name, {}),
                              mc["discrete"], mc["signals"], mc["sampled_data"],
                              mc.get("requirements")))
    return out


def supervisor_tables(cfg: Config, m: Json) -> list[str]:
    """The modes (each mode's condition and sampled-data figures) and the transitions."""
    sup = m["supervisor"]
    conds = sup.get("conditions", {})
    out = [_row(["mode", "name", "condition", "sampled-data loop", "IR sha256"]),
           _row(["---"] * 5)]
    for k, name in enumerate(sup["modes"]):
        mc = m["mode_controllers"][name]
        sd = mc["sampled_data"]
        cond = conds.get(name, "-") if isinstance(conds, dict) else "-"
        out.append(_row([str(k), f"`{name}`", str(cond),
                         f"{'stable' if sd['stable'] else 'NOT stable'}, radius "
                         f"{sd['spectral_radius']:.6g}, least damping "
                         f"{_g(sd.get('least_damping'))}", f"`{mc['ir_sha256'][:12]}...`"]))
    out += ["", f"Initial mode `{sup['initial']}`, safe mode `{sup['safe']}` (on any invalid "
            "mode value); inactive controllers " + str(sup.get("inactive", "-")) + ".", ""]
    out += [_row(["from", "to", "guard", "dwell [steps]", "priority"]), _row(["---"] * 5)]
    for tr in sup["transitions"]:
        out.append(_row([f"`{tr['from']}`", f"`{tr['to']}`", f"`{tr['guard']}`",
                         str(tr["dwell"]), str(tr["priority"])]))
    return out


@dataclass(frozen=True)
class Job:
    """A figure to draw: where, and what from (picklable, for a worker process)."""

    path: Path
    kind: str            # "diagram" or "steps"
    data: Any


def _key(*parts: Any) -> str:
    """A figure's file key: a digest of what it is drawn from and of the drawing code."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return _digest(blob)


def draw(job: Job) -> None:
    """Draw one figure to its file (the work a worker process does)."""
    if job.kind == "diagram":
        d, title = job.data
        _save(diagram_figure(d, title), job.path)
    else:
        runs, title, units = job.data
        _save(responses_figure(runs, title, units), job.path)


def page(name: str, yaml_path: Path, manifest_path: Path, fig_dir: Path,
         fig_rel: str) -> tuple[str, list[Job]]:
    """The gallery page of one example, and the figures it needs that are not drawn yet.

    A figure's file name is a digest of what it is drawn from, so a loop that two examples
    share (a supervisor's mode and the single example it comes from) is drawn once.

    Parameters
    ----------
    name : str
        The example's name (``r50_hover_lon``).
    yaml_path, manifest_path : Path
        ``examples/<name>.yaml`` and ``generated/<name>/manifest.json``.
    fig_dir : Path
        Where the figures are written.
    fig_rel : str
        How the page refers to ``fig_dir`` (a relative path).

    Returns
    -------
    (str, list of Job)
        The page (MyST Markdown) and the figures to draw (none when all are current).
    """
    text = yaml_path.read_text("utf-8")
    m = json.loads(manifest_path.read_bytes())
    cfg = load_config(yaml_path)
    jobs: list[Job] = []
    lines = [f"# {name}", "", header(text), "",
             "```{code-block} console", f"$ cdmgen build examples/{name}.yaml",
             f"$ cdmgen verify examples/{name}.yaml", "```", "",
             "## Key figures", "", *figures_table(name, m, cfg), ""]
    if cfg.supervisor is not None:
        lines += ["## Modes and transitions", "", *supervisor_tables(cfg, m), ""]
    for ctl in _controllers(cfg, m):
        what = f" of mode `{ctl.label}`" if ctl.label else ""
        loops = loop_records(ctl.design) if ctl.design else []
        if loops:
            lines += [f"## The loops{what}", "", *loops_table(ctl.design), ""]
        table = margins_table(ctl.design) if ctl.design else []
        if table or ctl.requirements:
            lines += [f"## Margins of the finished vehicle{what}", "",
                      "Each command's loop broken with every other loop closed (the "
                      "continuous loop of the design record; verify prints the sampled-data "
                      "loop's), nominal and on the worst perturbation corner "
                      "([the margins page](../guide/margins.md)).", "", *table, "",
                      *requirements_lines(ctl.requirements), ""]
        for k, d in enumerate(loops):
            title = "Coefficient diagram"
            if len(loops) > 1:
                title += (f", loop {k} ({(d.get('margins') or {}).get('break_point', '-')}"
                          f" -> {d.get('reference', '-')})")
            record = {a: b for a, b in d.items() if a != "name"}
            fname = f"cd_{_key(record, title)}.png"
            jobs.append(Job(fig_dir / fname, "diagram", (record, title)))
            lines += [f"```{{figure}} {fig_rel}/{fname}", f":alt: {title}", "",
                      f"{title}{what}: the closed-loop coefficients against the target, the "
                      "stability indices against their limits.", "```", ""]
        plant = build_plant(ctl.config.plant)
        runs = step_runs(ctl.config, m, ctl.design, ctl.discrete, ctl.signals, ctl.sampled)
        title = "Sampled-data loop, step responses"
        units = dict(plant.units)
        fname = "steps_" + _key(ctl.discrete, ctl.signals, m.get("limits"), m["sample_time"],
                                [x.tolist() for x in plant.matrices()],
                                ctl.config.discretization.computation_delay, units,
                                ctl.sampled["spectral_radius"]) + ".png"
        jobs.append(Job(fig_dir / fname, "steps", (runs, title, units)))
        scaled = [r.reference for r in runs if r.scaled]
        note = (f" The step in {', '.join(scaled)} is scaled down so that no command passes "
                "its limit." if scaled else "")
        lines += [f"## Step responses{what}", "",
                  f"```{{figure}} {fig_rel}/{fname}", f":alt: {title}", "",
                  "A step in each reference, the others at zero: the loop the C runs (the "
                  "config's plant sampled by a zero-order hold, the controller's discrete "
                  "matrices as the target type rounds them, in float64), without the limits."
                  + note + (" Deviations from the mode's trim." if ctl.label else ""), "```",
                  ""]
    lines += ["## The configuration", "", f"```{{literalinclude}} ../../examples/{name}.yaml",
              ":language: yaml", "```", ""]
    return "\n".join(lines), [j for j in jobs if not j.path.is_file()]


def index_page(names: Sequence[str], titles: dict[str, str]) -> str:
    """The gallery's landing page: a toctree and one line per example."""
    lines = ["# Examples gallery", "",
             "Every bundled example (`examples/*.yaml`), with what it shows, its key figures, "
             "its coefficient diagrams and step responses. Each page is written when the "
             "manual is built, from the example's configuration and its committed build "
             "(`generated/<name>/manifest.json`): nothing on it is typed in by hand but the "
             "example's own header comment.", "",
             "```{toctree}", ":hidden:", "", *names, "```", ""]
    for n in names:
        lines.append(f"- [{n}]({n}.md): {titles.get(n, '')}")
    return "\n".join(lines) + "\n"


def first_sentence(yaml_text: str) -> str:
    """The first sentence of an example's header comment, for the gallery's index."""
    words: list[str] = []
    for line in yaml_text.splitlines():
        if not line.startswith("#"):
            break
        s = line[1:].strip()
        if not s:
            break
        words.append(s)
    text = " ".join(words)
    cut = re.search(r"[a-z0-9)]{3}\.\s", text)   # not after an initial or "J."
    if cut:
        text = text[:cut.end() - 1]
    if len(text) > 240:
        text = text[:240].rsplit(" ", 1)[0] + " ..."
    return _escape(text)


def write(root: Path, out: Path, workers: int | None = None) -> list[str]:
    """Write the gallery: ``out/index.md``, ``out/<name>.md`` and ``out/figures/``.

    Parameters
    ----------
    root : Path
        The repository (``examples/`` and ``generated/`` in it).
    out : Path
        The gallery's folder in the manual's source (generated, not committed).
    workers : int, optional
        Processes drawing the missing figures (default: one per CPU); 1 draws in this one.

    Returns
    -------
    list of str
        The examples, in name order.
    """
    names = sorted(p.stem for p in (root / "examples").glob("*.yaml"))
    fig_dir = out / "figures"
    titles = {}
    jobs: dict[Path, Job] = {}
    for n in names:
        yaml_path = root / "examples" / f"{n}.yaml"
        titles[n] = first_sentence(yaml_path.read_text("utf-8"))
        text, todo = page(n, yaml_path, root / "generated" / n / "manifest.json", fig_dir,
                          "figures")
        jobs.update((j.path, j) for j in todo)
        _write(out / f"{n}.md", text)
    _write(out / "index.md", index_page(names, titles))
    fig_dir.mkdir(parents=True, exist_ok=True)
    n_workers = min(len(jobs), workers or os.cpu_count() or 1)
    if n_workers > 1:
        with ProcessPoolExecutor(n_workers) as pool:
            list(pool.map(draw, jobs.values()))
    else:
        for job in jobs.values():
            draw(job)
    used: set[str] = set()
    for n in names:
        used |= set(re.findall(r"figures/([\w.-]+\.png)", (out / f"{n}.md").read_text("utf-8")))
    for stale in {p.name for p in fig_dir.glob("*.png")} - used:
        (fig_dir / stale).unlink()
    return names


def _write(path: Path, text: str) -> None:
    if not path.is_file() or path.read_text("utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, "utf-8")
