"""``cdmgen tune``: what it claims, checked without its own evaluator; determinism; bad input.

The independent check reads the plant from the YAML file with this file's own evaluation of
its entries, samples it with scipy's matrix exponential (ZOH), closes it with the discrete
controller exactly as ``manifest.json`` gives it, and finds each input's stable gain interval
and phase margin from the eigenvalues of the closed loop with a real gain (or a unit complex
factor) on that input alone, scanned outwards from 1 and bisected where the loop first goes
unstable: no frequency response, no cdmgen model or loop code.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import yaml

import cdmgen
from cdmgen.config.core import load_config, loads_config
from cdmgen.design.requirements import Outcome
from cdmgen.tune import TuneResult, edit

from .conftest import ROOT, run_cli

pytestmark = pytest.mark.xdist_group("tune")

CASE = ROOT / "tests" / "cases" / "two_masses.yaml"
BUDGET = 80   # enough for this case from its start (a few seconds on an idle machine)


# --------------------------------------------------------------------------- independent


def _plants(path: Path) -> list[tuple[str, np.ndarray, np.ndarray, list[str], list[str]]]:
    """The plant and every corner of ``verify.perturbations``, read from the YAML text."""
    doc = yaml.safe_load(path.read_text())
    pl = doc["plant"]
    ss = pl["state_space"]
    nominal = {k: float(v) for k, v in pl["parameters"].items()}
    pert = doc["verify"]["perturbations"]

    def mat(rows: list[list[object]], env: dict[str, float]) -> np.ndarray:
        return np.array([[float(eval(str(x), {"__builtins__": {}}, env)) for x in r]
                         for r in rows])

    envs = [("nominal", nominal)]
    for signs in itertools.product((-1, 1), repeat=len(pert)):
        env = dict(nominal)
        for (name, rel), sg in zip(pert.items(), signs, strict=True):
            env[name] = nominal[name] * (1 + sg * rel)
        label = " ".join(f"{n}{'+' if sg > 0 else '-'}{rel * 100:g}%"
                         for (n, rel), sg in zip(pert.items(), signs, strict=True))
        envs.append((label, env))
    return [(label, mat(ss["A"], e), mat(ss["B"], e), ss["states"], ss["inputs"])
            for label, e in envs]


def _loop(man: dict, a: np.ndarray, b: np.ndarray, states: list[str], inputs: list[str],
          channel: int, factor: complex) -> float:
    """Spectral radius of the sampled loop with ``factor`` on one command channel."""
    t = man["sample_time"]
    d = man["discrete"]
    ak, bk, ck, dk = (np.array(d[k], dtype=float) for k in ("A", "B", "C", "D"))
    nr = len(man["signals"]["ref"])
    cmd = [inputs.index(c) for c in man["signals"]["cmd"]]
    meas = [states.index(m) for m in man["signals"]["meas"]]
    n, m = a.shape[0], len(cmd)
    e = scipy.linalg.expm(np.block([[a, b[:, cmd]], [np.zeros((m, n + m))]]) * t)
    ad, bd = e[:n, :n], e[:n, n:]
    cy = np.eye(n)[meas]
    f = np.eye(m, dtype=complex)
    f[channel, channel] = factor
    by, dy = bk[:, nr:], dk[:, nr:]
    closed = np.block([[ad + bd @ f @ dy @ cy, bd @ f @ ck], [by @ cy, ak]])
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


def _boundary(stable_at: Callable[[float], bool], top: float, step: float) -> float:
    """The first x in (0, top] where ``stable_at`` fails, scanning by ``step`` from 0 and
    bisecting the step where it does (``top`` when it never fails)."""
    lo = 0.0
    while lo < top:
        hi = min(lo + step, top)
        if not stable_at(hi):
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if stable_at(mid):
                    lo = mid
                else:
                    hi = mid
            return 0.5 * (lo + hi)
        lo = hi
    return top


def independent_margins(man: dict, path: Path) -> dict[str, dict[str, dict[str, float]]]:
    """Per plant (by corner label, ``nominal`` first) and input: the stable gain interval
    ``down``, ``up`` [dB] and the phase margin [deg], that input broken with every other
    loop closed."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for label, a, b, states, inputs in _plants(path):
        assert _loop(man, a, b, states, inputs, 0, 1.0) < 1.0, "unstable plant"
        plant = (a, b, states, inputs)
        out[label] = {}
        for ch, cmd in enumerate(man["signals"]["cmd"]):
            def by_gain(db: float, ch: int = ch, plant: tuple = plant) -> bool:
                return _loop(man, *plant, ch, 10 ** (db / 20)) < 1.0

            def by_phase(deg: float, ch: int = ch, plant: tuple = plant) -> bool:
                return all(_loop(man, *plant, ch, complex(math.cos(s * math.radians(deg)),
                                                          math.sin(s * math.radians(deg))))
                           < 1.0 for s in (-1, 1))

            out[label][cmd] = {"up": _boundary(by_gain, 40.0, 0.5),
                               "down": -_boundary(lambda x, f=by_gain: f(-x), 40.0, 0.5),
                               "phase": _boundary(by_phase, 180.0, 1.0)}
    return out


def agrees(outcome: Outcome, figs: dict[str, dict[str, dict[str, float]]]) -> None:
    """The reported figures (nominal and the worst corner) are the independent ones: 0.3 dB
    (a side beyond 40 dB counts as unbounded) and 1.5 deg."""
    for r in outcome.results:
        label = r.corner or "nominal"
        mine = figs[label][r.where]
        if r.requirement.key == "gain_margin_db":
            assert isinstance(r.figure, tuple)
            lo, hi = r.figure
            for got, ref in ((hi, mine["up"]), (None if lo is None else -lo, -mine["down"])):
                if ref >= 40.0:
                    assert got is None or got > 39.0, (r, mine)
                else:
                    assert got is not None and got == pytest.approx(ref, abs=0.3), (r, mine)
        elif r.requirement.key == "phase_margin_deg":
            assert r.figure == pytest.approx(mine["phase"], abs=1.5), (r, mine)
    # the corner rows are the worst corners
    for r in outcome.results:
        if r.requirement.scope == "corners" and r.requirement.key == "phase_margin_deg":
            worst = min(f[r.where]["phase"] for lab, f in figs.items() if lab != "nominal")
            assert r.figure == pytest.approx(worst, abs=1.5)


# --------------------------------------------------------------------------- the claims


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, TuneResult]:
    out = tmp_path_factory.mktemp("tune") / "two_masses_tuned.yaml"
    res = cdmgen.tune(CASE, seed=1, max_evals=BUDGET)
    out.write_text(res.text)
    return out, res


def test_the_tuned_vehicle_meets_what_it_claims_checked_independently(
        tuned: tuple[Path, TuneResult]) -> None:
    """A plant not in the repo: the start misses 45 deg; the tuned file meets +/-6 dB and
    45 deg nominal and at all 8 corners, by bisection on the closed loop's eigenvalues."""
    out, res = tuned
    assert res.before is not None and not res.before.met
    assert res.met and res.after.met and not res.misses
    man = cdmgen.build(out).manifest
    figs = independent_margins(man, out)
    assert len(figs) == 9
    for label, per in figs.items():
        for cmd, f in per.items():
            assert f["up"] >= 6.0 and f["down"] <= -6.0 and f["phase"] >= 45.0, (label, cmd)
    agrees(res.after, figs)
    assert res.worst_ratio > 1.0


def test_the_tuned_file_is_the_same_file_with_the_tuned_values(
        tuned: tuple[Path, TuneResult]) -> None:
    out, _res = tuned
    old, new = CASE.read_text().splitlines(), out.read_text().splitlines()
    assert len(old) == len(new)
    changed = [i for i, (a, b) in enumerate(zip(old, new, strict=True)) if a != b]
    assert changed, "nothing was tuned"
    for i in changed:  # only gammas, tau and degree lines, every comment kept
        assert new[i].split(":")[0].strip() in ("gammas", "tau", "controller"), new[i]
        if "#" in old[i]:
            assert old[i][old[i].index("#"):] in new[i]
    cfg = load_config(out)
    assert cfg.design.loops[0].tau != load_config(CASE).design.loops[0].tau
    # it stays a CDM design with gammas and tau, and it builds as it is
    assert all(lp.method == "cdm" and lp.gammas and isinstance(lp.tau, float)
               for lp in cfg.design.loops)
    assert run_cli("design", out).code == 0


def test_the_fast_figures_equal_the_independent_ones_on_the_start() -> None:
    """The tuner's float evaluator on the configuration as given (it misses 45 deg)."""
    from cdmgen.build import build
    from cdmgen.tune.run import figures_of

    res = build(load_config(CASE))
    mine = figures_of(res)
    figs = independent_margins(res.manifest, CASE)
    for i, label in enumerate(mine["labels"]):
        for j, cmd in enumerate(mine["inputs"]):
            ref = figs[label][cmd]
            assert mine["phase_deg"][i][j] == pytest.approx(ref["phase"], abs=1.5)
            hi, lo = mine["gain_hi_db"][i][j], mine["gain_lo_db"][i][j]
            assert (hi > 39.0) if ref["up"] >= 40.0 else hi == pytest.approx(ref["up"],
                                                                                abs=0.3)
            assert (lo < -39.0) if ref["down"] <= -40.0 else lo == pytest.approx(
                ref["down"], abs=0.3)
    assert min(mine["phase_deg"][0]) < 45.0


def test_the_float_matching_is_the_exact_one() -> None:
    """Every loop's Ac and Bc from the tuner's float solve equal the exact design's, also
    for a loop designed on the plant with the earlier loop closed (no subsystem)."""
    from cdmgen.design import design
    from cdmgen.plant.core import build as build_plant
    from cdmgen.tune.space import Space

    text = CASE.read_text().replace("      subsystem: [x2, v2]\n", "")
    for cfg in (load_config(CASE), loads_config(text + "allow_unstable: true\n", "x.yaml")):
        plant = build_plant(cfg.plant)
        d = design(cfg, plant)
        space = Space(cfg, plant, d)
        ctls = space.controllers(space.start())
        assert ctls is not None
        for ld, (ac, bc) in zip(d.loops, ctls, strict=True):
            ex_ac = np.array([float(x) for x in ld.controller.ac])
            assert np.allclose(ac, ex_ac, rtol=1e-9, atol=1e-12)
            for eb, fb in zip(ld.controller.bc, bc, strict=True):
                assert np.allclose(fb, [float(x) for x in eb], rtol=1e-8, atol=1e-12)


# --------------------------------------------------------------------------- determinism


def test_the_same_seed_and_budget_give_the_same_bytes_whatever_the_workers() -> None:
    a = cdmgen.tune(CASE, seed=3, max_evals=24, workers=2)
    b = cdmgen.tune(CASE, seed=3, max_evals=24, workers=1)
    assert a.text == b.text and a.changes == b.changes
    assert a.text != CASE.read_text()


# --------------------------------------------------------------------------- the command


def test_the_command_writes_the_file_and_exits_1_when_a_requirement_is_missed(
        tmp_path: Path) -> None:
    out = tmp_path / "t.yaml"
    r = run_cli("tune", CASE, "-o", out, "--max-evals", "1", "--json", "--no-progress")
    assert r.code == 1, r.err
    doc = json.loads(r.out)
    assert doc["met"] is False and doc["misses"] and doc["output"] == str(out)
    assert {row["key"] for row in doc["after"]["results"]} == {"gain_margin_db",
                                                               "phase_margin_deg"}
    assert doc["before"] == doc["after"]
    assert out.read_text() == CASE.read_text()  # the start is the best one evaluation found
    r = run_cli("tune", CASE, "-o", out, "--max-evals", "1", "--no-progress")
    assert r.code == 1 and "MISSED: phase_margin_deg (nominal) at f1: " in r.out
    assert "before" in r.out and "after" in r.out


def test_a_config_with_a_tune_section_generates_the_same_c(tmp_path: Path) -> None:
    text = CASE.read_text()
    cut = text[:text.index("tune:")]
    with_tune = cdmgen.build(loads_config(text, "two_masses.yaml")).files
    without = cdmgen.build(loads_config(cut, "two_masses.yaml")).files
    assert with_tune == without


BAD = [
    ("no_loop", "tune:\n  loops:\n    f3: {tau: [1, 2]}\n", "tune.loops.f3", "names no loop"),
    ("ranges", "tune:\n  loops:\n    f1: {bc_degree: [[1, 2], [1, 2]]}\n",
     "tune.loops.f1.bc_degree", "ranges"),
    ("low_high", "tune:\n  loops:\n    f1: {tau: [2, 1]}\n", "tune.loops.f1.tau", "low <= high"),
    ("hold", "tune:\n  loops:\n    f1: {hold: true, tau: [1, 2]}\n", "tune.loops.f1.hold",
     "held loop"),
    ("unpinned", "tune:\n  loops:\n    f1: {fixed: {k1: [0, 1]}}\n", "tune.loops.f1.fixed.k1",
     "not pinned"),
    ("key", "tune:\n  loops:\n    f1: {gamma: [1, 2]}\n", "tune.loops.f1.gamma", "unknown key"),
    ("improper", "tune:\n  loops:\n    f1: {ac_degree: [0, 0], bc_degree: [[3, 3]]}\n",
     "tune.loops.f1", "proper"),
]


@pytest.mark.parametrize("name, section, key, words", BAD, ids=[b[0] for b in BAD])
def test_bad_tune_sections_exit_2_naming_file_line_and_key(tmp_path: Path, name: str,
                                                           section: str, key: str,
                                                           words: str) -> None:
    text = CASE.read_text()
    text = text[:text.index("tune:")] + section
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(text)
    out = tmp_path / "out.yaml"
    r = run_cli("tune", cfg, "-o", out, "--max-evals", "2", "--no-progress")
    assert r.code == 2, (r.out, r.err)
    line = r.err.strip()
    assert "\n" not in line and "Traceback" not in line
    assert f"{cfg}:" in line and f": {key}: " in line and words in line, line
    head = line.split(": ")[0]
    assert head.rsplit(":", 1)[1].isdigit()
    assert not out.exists()


def test_tune_refuses_a_supervisor_config_and_a_zero_budget(tmp_path: Path) -> None:
    sup = (ROOT / "examples" / "r50_mission.yaml").read_text() + \
        "tune:\n  loops:\n    d_lon: {tau: [1, 2]}\n"
    cfg = tmp_path / "sup.yaml"
    cfg.write_text(sup)
    r = run_cli("tune", cfg, "-o", tmp_path / "o.yaml")
    assert r.code == 2 and "single-controller" in r.err and f"{cfg}:" in r.err
    r = run_cli("tune", CASE, "-o", tmp_path / "o.yaml", "--max-evals", "0")
    assert r.code == 2 and "--max-evals" in r.err
    assert not (tmp_path / "o.yaml").exists()


# --------------------------------------------------------------------------- the editor


def test_edits_keep_comments_and_add_missing_keys() -> None:
    text = ("# head\nd:\n  a: [1, 2]   # kept\n  c: {x: 1}\n  b:\n    - 3\n    - 4\n"
            "  m:\n    p: 1  # p\nz: 1\n")
    out = edit.apply(text, [edit.Edit(("d", "a"), "[5, 6.5]"), edit.Edit(("d", "b"), "[7]"),
                            edit.Edit(("d", "c", "y"), "2"), edit.Edit(("d", "m", "q"), "3"),
                            edit.Edit(("d", "n"), "{k: 1}")])
    assert yaml.safe_load(out) == {"d": {"a": [5, 6.5], "c": {"x": 1, "y": 2}, "b": [7],
                                         "m": {"p": 1, "q": 3}, "n": {"k": 1}}, "z": 1}
    assert "# head" in out and "# kept" in out and "# p" in out
    assert edit.number(7.0) == "7" and edit.number(0.000123456789) == "0.000123457"
    assert edit.number(1.5e-7) == "1.5e-07" and edit.number(2e-7) == "2.0e-07"
    assert yaml.safe_load(edit.number(2e-7)) == 2e-7   # a float for YAML 1.1 too


def test_pinned_coefficients_are_knobs_within_their_bounds_and_follow_the_degrees() -> None:
    """A SIMO loop with ``k2`` (the constant of the second row) pinned and freed within
    [0, 0.5]: the cube maps it between its bounds; with the first row one degree higher the
    same coefficient is named ``k3`` and the tuned text says so."""
    from cdmgen.plant.core import build as build_plant
    from cdmgen.tune.matching import Degrees
    from cdmgen.tune.run import _edits
    from cdmgen.tune.space import Space

    text = """name: simo
plant:
  transfer_function: {num_rows: [[1], [1, 0]], den: [1, 3, 3, 1], outputs: [y, dy]}
design:
  outputs: [y, dy]
  controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1, 1]}
  gammas: [2.5, 2, 2]
  tau: 2
  fixed: {k2: 0.1}   # pinned
tune:
  loops:
    u: {bc_degree: [[1, 2], [1, 1]], fixed: {k2: [0, 0.5]}}
"""
    cfg = loads_config(text, "simo.yaml")
    space = Space(cfg, build_plant(cfg.plant), None)
    (ls,) = space.loops
    assert ls.choices == (Degrees(1, (1, 1)), Degrees(1, (2, 1)))
    x0, s0 = space.encode(space.start())
    assert s0 == (0,) and x0[-1] == pytest.approx(0.2)   # 0.1 in [0, 0.5]
    x = x0.copy()
    x[-1] = 1.0
    (lp,) = space.decode(x, (1,))
    assert lp.degrees == Degrees(1, (2, 1)) and lp.fixed == (("k3", 0.5),)
    assert len(lp.gammas) == 4   # one more unknown (k2 of row 0), one more gamma
    edits, changes = _edits(space, (lp,))
    out = edit.apply(text, edits)
    new = loads_config(out, "simo.yaml").design
    assert new.fixed == (("k3", 0.5),) and new.controller.bc_degree == (2, 1)
    assert "# pinned" in out and any("fixed" in c for c in changes)
