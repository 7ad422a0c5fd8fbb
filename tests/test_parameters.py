"""Named parameters of user plants: exact expressions, safe parsing, uncertainty, units.

A mass-spring-damper as a transfer function and a DC servo in state space declare
``plant.parameters`` and use them in their entries; verify runs the corner grid over them
and the report's Monte Carlo perturbs them, through the same mechanism as the R-50's.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from cdmgen.build import build
from cdmgen.config.core import load_config, loads_config
from cdmgen.config.expr import ExprError, parse_expression
from cdmgen.plant.core import build as build_plant
from cdmgen.report import figures as figs
from cdmgen.report.perturb import plan, plants
from cdmgen.report.study import nominal
from cdmgen.report.variants import load_variants
from cdmgen.verify.scenarios import perturbed_plants

from .conftest import run_cli

MSD = """\
name: msd
plant:
  transfer_function: {num: [k], den: [m, c, k], input: f, outputs: [x]}
  parameters: {m: 1.0, c: 0.4, k: 4.0}
  units: {x: m, f: N}
design:
  controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: 2}
  gammas: [2.5, 2, 2]
  tau: 2
codegen:
  limits: {f: [-50, 50]}
verify:
  duration: 30
  disturbance: {time: 15}
  random_steps: 1000
  perturbations: {k: 0.3, c: 0.3}
"""

SERVO = """\
name: servo
plant:
  state_space:
    A: [[0, 1], [0, -b/J]]
    B: [[0], [K/J]]
    C: [[1, 0], [0, 1]]
    states: [angle, rate]
    inputs: [volts]
    outputs: [angle, rate]
  parameters: {J: 0.01, b: 0.1, K: 0.5}
  units: {angle: rad, rate: rad/s, volts: V}
design:
  input: volts
  outputs: [angle]
  controller: {ac_degree: 1, bc_degree: 1}
  gammas: [2.5, 2]
  tau: 0.2
codegen:
  limits: {volts: [-12, 12]}
verify:
  duration: 30
  disturbance: {time: 15}
  random_steps: 1000
  perturbations: {J: 0.2, b: 0.2}
"""


def _write(tmp_path: Path, text: str, name: str = "plant.yaml") -> Path:
    cfg = tmp_path / name
    cfg.write_text(text)
    return cfg


# ---------------------------------------------------------------------------- exactness


def test_expressions_are_evaluated_exactly() -> None:
    env = {"c": Fraction(2, 5), "m": Fraction(3), "g": Fraction(981, 100),
           "l": Fraction(1, 2), "k": Fraction(4)}
    assert parse_expression("c/m", env).exact(env) == Fraction(2, 15)
    assert parse_expression("-g/l", env).exact(env) == Fraction(-981, 50)
    assert parse_expression("k*2", env).exact(env) == 8
    assert parse_expression("0.1 + 0.2", env).exact(env) == Fraction(3, 10)   # not 0.30..04
    assert parse_expression("1/3", env).exact(env) == Fraction(1, 3)
    assert parse_expression("(m + 1)**2 - l**-1", env).exact(env) == 14
    assert parse_expression("1e-3*k", env).exact(env) == Fraction(1, 250)
    e = parse_expression("c/m", env)
    assert e.names == {"c", "m"}
    assert e.array({"c": np.array([0.4, 0.8]), "m": 3.0}).tolist() == [0.4 / 3, 0.8 / 3]


def test_plant_entries_are_exact_rationals() -> None:
    cfg = loads_config(MSD.replace("den: [m, c, k]", "den: [m, c/m, k]").replace(
        "m: 1.0", "m: 3"))
    pl = build_plant(cfg.plant)
    assert pl.tf is not None
    assert pl.tf[0] == (Fraction(3), Fraction(2, 15), Fraction(4))
    assert pl.parameters == {"m": 3, "c": Fraction(2, 5), "k": 4}
    ss = build_plant(loads_config(SERVO).plant)
    assert ss.a[1][1] == Fraction(-10) and ss.b[1][0] == Fraction(50)
    assert ss.units == {"angle": "rad", "rate": "rad/s", "volts": "V"}
    over = build_plant(loads_config(SERVO).plant, {"J": Fraction(1, 50)})
    assert over.a[1][1] == -5 and over.b[1][0] == 25


# ---------------------------------------------------------------------------- bad input

HOSTILE = [
    ("import", "__import__('os')", "function calls are not allowed"),
    ("attribute", "m.__class__", "attribute access is not allowed"),
    ("dunder-chain", "().__class__.__bases__", "attribute access is not allowed"),
    ("lambda", "lambda: 1", "'lambda' is not allowed"),
    ("long", "+".join(["m"] * 150), "longer than 200 characters"),
    ("overflow", "1e999", "not finite"),
    ("unknown-name", "q/m", "unknown name 'q'"),
    ("typo-name", "kk*2", "did you mean 'k'"),
    ("power-bomb", "(k**64)**64", "exceeds 4096 bits"),
    ("tower", "10**64**64", "constant integer exponent"),
    ("xor", "k^2", "write '**'"),
    ("subscript", "m[0]", "subscripts are not allowed"),
    ("string", "'1'", "is not a number"),
    ("syntax", "c/", "is not an expression"),
    ("div-zero", "k/(m - 1)", "divides by zero"),
    ("too-large", "1e200 * 1e200", "too large"),
    ("newline", "k\\n*2", "control characters"),
]


@pytest.mark.parametrize("case", HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_expressions_exit_2_with_one_line(case: tuple[str, str, str],
                                                  tmp_path: Path) -> None:
    _id, text, words = case
    quoted = '"' + text.replace('"', '\\"') + '"'
    cfg = _write(tmp_path, MSD.replace("den: [m, c, k]", f"den: [m, {quoted}, k]"))
    res = run_cli("design", cfg)
    assert res.code == 2, (res.code, res.out, res.err)
    assert res.out == ""
    lines = res.err.rstrip("\n").split("\n")
    assert len(lines) == 1 and "Traceback" not in res.err, res.err
    assert lines[0].startswith(f"{cfg}:3: plant.transfer_function.den[1]: "), lines[0]
    assert words in lines[0], lines[0]


def test_the_parser_never_evaluates(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    for text in ("__import__('os').system('touch pwned')", "open('pwned', 'w')",
                 "[x for x in ().__class__.__base__.__subclasses__()]"):
        with pytest.raises(ExprError):
            parse_expression(text, {"m": Fraction(1)})
    assert not (tmp_path / "pwned").exists()


BAD = [
    ("perturb-unknown", MSD.replace("{k: 0.3, c: 0.3}", "{k: 0.3, zeta: 0.3}"), 16,
     "verify.perturbations.zeta", "unknown parameter 'zeta'"),
    ("perturb-no-parameters", MSD.replace("  parameters: {m: 1.0, c: 0.4, k: 4.0}\n", "")
     .replace("[k]", "[4]").replace("[m, c, k]", "[1, 0.4, 4]"), 15,
     "verify.perturbations.k", "declares none"),
    ("report-unknown", MSD + "report: {perturbations: {mass: 0.1}}\n", 17,
     "report.perturbations.mass", "the plant's parameters: m, c, k"),
    ("absolute-unknown", MSD + "report: {absolute: {x: 0.1}}\n", 17,
     "report.absolute.x", "unknown parameter 'x'"),
    ("r50-unknown", """\
plant: {builtin: r50}
design:
  input: d_lon
  outputs: [u, theta, w]
  controller: {ac_degree: 0, ac_fixed_factor: [1, 0], bc_degree: [1, 1, 0]}
  gammas: [2.5, 2, 2, 2, 2]
  tau: auto
verify: {perturbations: {Xuu: 0.3}}
""", 8, "verify.perturbations.Xuu", "did you mean 'Xu'"),
    ("parameter-name", MSD.replace("m: 1.0", "lambda: 1.0"), 4, "plant.parameters.lambda",
     "not a Python keyword"),
    ("parameter-value", MSD.replace("m: 1.0", "m: heavy"), 4, "plant.parameters.m",
     "must be a number"),
    ("units-unknown-signal", MSD.replace("{x: m, f: N}", "{y: m}"), 5, "plant.units.y",
     "unknown signal 'y'"),
    ("units-bad-text", MSD.replace("{x: m, f: N}", "{x: '$\\\\alpha$'}"), 5, "plant.units.x",
     "a unit is"),
    ("ss-unknown-name", SERVO.replace("K/J", "Kt/J"), 5, "plant.state_space.B[1][0]",
     "did you mean 'K'"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_parameters_exit_2_naming_the_key(case: tuple, tmp_path: Path) -> None:
    _id, text, line, key, words = case
    cfg = _write(tmp_path, text)
    res = run_cli("design", cfg)
    assert res.code == 2, (res.code, res.out, res.err)
    lines = res.err.rstrip("\n").split("\n")
    assert len(lines) == 1, res.err
    assert lines[0].startswith(f"{cfg}:{line}: {key}: "), lines[0]
    assert words in lines[0], lines[0]


# ---------------------------------------------------------------------------- uncertainty


@pytest.mark.parametrize("text", [MSD, SERVO], ids=["transfer_function", "state_space"])
def test_batched_corners_are_the_exact_corners(text: str) -> None:
    """The report's batched plants have the transfer functions of verify's exact corners.

    The batch shares the nominal C (a change of state basis when the parameters move C, as
    k does in the numerator of the mass-spring-damper), so the state matrices differ;
    their frequency responses at a few points agree to rounding (1e-12 relative: float64
    arithmetic on well-scaled 2x2 systems).
    """
    cfg = loads_config(text)
    res = build(cfg)
    corners, notes = perturbed_plants(res)
    assert len(corners) == 4 and notes == []
    variants = load_variants(cfg)
    study = plan(cfg, variants, 0)
    assert [p.name for p in study.perturbations] == [k for k, _ in cfg.verify.perturbations]
    a, b = plants(variants[0], study, study.corners)
    _a0, _b0, c0, d0 = res.design.plant.matrices()
    for i, (label, (ae, be, ce, de)) in enumerate(corners):
        assert label == study.corner_label(i)
        for s in (0.3j, 1.0 + 2.0j, 7.0j):
            g_exact = ce @ np.linalg.solve(s * np.eye(len(ae)) - ae, be) + de
            g_batch = c0 @ np.linalg.solve(s * np.eye(len(a[i])) - a[i], b[i]) + d0
            np.testing.assert_allclose(g_batch, g_exact, rtol=1e-12, atol=0)


@pytest.mark.parametrize("text", [MSD, SERVO], ids=["transfer_function", "state_space"])
def test_verify_runs_the_corner_grid_of_a_user_plant(text: str, tmp_path: Path) -> None:
    cfg = _write(tmp_path, text)
    res = run_cli("verify", cfg)
    assert res.code == 0, res.out + res.err
    names = [k for k, _ in load_config(cfg).verify.perturbations]
    corners = [line for line in res.out.splitlines() if line.strip().startswith("perturbed ")]
    assert len(corners) == 4, res.out
    for sign0 in "-+":
        for sign1 in "-+":
            amounts = dict(load_config(cfg).verify.perturbations)
            label = (f"perturbed {names[0]}{sign0}{amounts[names[0]] * 100:g}% "
                     f"{names[1]}{sign1}{amounts[names[1]] * 100:g}%")
            assert any(line.strip().startswith(label) and " yes " in line
                       for line in corners), (label, corners)
    assert "result: PASS" in res.out
    unit = "m" if "msd" in text else "rad"
    assert "max deviation" in res.out and f" {unit} <= tolerance" in res.out, res.out


def test_report_studies_the_robustness_of_a_user_plant(tmp_path: Path) -> None:
    cfg = _write(tmp_path, MSD)
    out = tmp_path / "rep"
    res = run_cli("report", cfg, "-o", out, "--monte-carlo", "50", "--faults", "none",
                  "--no-compare", "--no-progress")
    assert res.code == 0, res.err
    md = (out / "summary.md").read_text()
    rob = md[md.index("## Robustness\n"):]
    assert "k +/-30 %, c +/-30 %; corner grid of 4 plants and 50 Monte Carlo" in rob
    assert "| msd | 4/4 |" in rob and "% of 50 |" in rob
    assert (out / "envelope.png").stat().st_size > 15_000
    # no R-50 wording in a generic report
    assert "Pitch-rate" not in md and "Pitch-rate" not in res.out
    assert "(Fig. " not in md
    assert "disturbance peak [m]" in md


def test_the_servo_report_study_moves_the_declared_parameters() -> None:
    cfg = loads_config(SERVO)
    variants = load_variants(cfg)
    study = plan(cfg, variants, 20)
    a, _b = plants(variants[0], study, study.draws)
    j = study.draws[:, 0]
    # A[1][1] = -b/J: J moves by +/-20 %, b by +/-20 %
    np.testing.assert_allclose(a[:, 1, 1], -(0.1 * (1 + 0.2 * study.draws[:, 1]))
                               / (0.01 * (1 + 0.2 * j)), rtol=1e-14)


def test_a_user_plant_without_perturbations_says_which_to_name() -> None:
    cfg = loads_config(MSD.replace("  perturbations: {k: 0.3, c: 0.3}\n", ""))
    assert cfg.verify.perturbations == ()     # not the R-50's Xu, Xa, Mu, Mw
    corners, notes = perturbed_plants(build(cfg))
    assert corners == [] and any("m, c, k" in n and "verify.perturbations" in n
                                 for n in notes)
    study = plan(cfg, load_variants(cfg), 0)
    assert study.perturbations == () and any("m, c, k" in n for n in study.notes)


# ---------------------------------------------------------------------------- units, wording


def test_figures_use_the_configured_units() -> None:
    cfg = loads_config(MSD)
    v = load_variants(cfg)[0]
    fig = figs.responses([v], [nominal(v)])
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert "x [m]" in labels and "f [N]" in labels, labels
    assert not any("model units" in s for s in labels)


def test_an_impulse_after_the_end_of_the_run_gives_no_figure() -> None:
    """verify.duration shorter than verify.disturbance.time: NaN, not an IndexError."""
    from cdmgen.report.metrics import disturbance_metrics

    t = np.arange(100) * 0.1
    d = disturbance_metrics(t, np.zeros((2, 100)), 35.0)
    assert np.all(np.isnan(d.peak)) and np.all(np.isnan(d.recovery))


def test_the_improper_controller_hint_names_the_plant_signals(tmp_path: Path) -> None:
    """Not the R-50's {theta: q}: the user's output and the output that is its derivative."""
    text = SERVO.replace("controller: {ac_degree: 1, bc_degree: 1}",
                         "controller: {ac_degree: 1, bc_degree: 2}\n  fixed: {k2: 0.01}")
    cfg = _write(tmp_path, text)
    res = run_cli("build", cfg, "-o", tmp_path / "o")
    assert res.code == 2, res.out + res.err
    assert "{derivatives: {angle: rate}}" in res.err and "theta" not in res.err, res.err


def test_a_perturbation_that_degenerates_the_plant_is_bad_input() -> None:
    """m at -100 % puts a zero in front of the denominator: named, not a traceback."""
    from cdmgen.errors import DesignError

    cfg = loads_config(MSD.replace("{k: 0.3, c: 0.3}", "{m: 1.0}"))
    # the build's margins over the corners meet it first (issue 17), as verify's scenarios do
    with pytest.raises(DesignError, match=r"corner m-100%.*leading coefficient") as err:
        build(cfg)
    assert err.value.key == "verify.perturbations"
    res = build(loads_config(MSD))
    bad = dataclasses.replace(res, config=cfg)
    with pytest.raises(DesignError, match=r"corner m-100%.*leading coefficient") as err:
        perturbed_plants(bad)
    assert err.value.key == "verify.perturbations"


def test_the_batched_study_refuses_a_moving_feedthrough() -> None:
    """A biproper numerator whose leading coefficient moves changes D: refused, not wrong."""
    from cdmgen.errors import DesignError
    from cdmgen.report.perturb import nominal_outputs

    a = np.zeros((2, 2, 2))
    b = np.ones((2, 2, 1))
    c0, d0 = np.array([[1.0, 0.0]]), np.array([[0.5]])
    c = np.broadcast_to(c0, (2, 1, 2)).copy()
    same = nominal_outputs(a, b, c, np.broadcast_to(d0, (2, 1, 1)).copy(), c0, d0)
    assert same[0] is a and same[1] is b       # nothing moved: unchanged, bit for bit
    d = np.array([[[0.5]], [[0.6]]])
    with pytest.raises(DesignError, match="feedthrough D"):
        nominal_outputs(a, b, c, d, c0, d0)


def test_the_manuals_parameters_example_is_valid() -> None:
    """The manual's plant parameters: its YAML is a valid plant with the documented
    perturbations (docs/guide/configuration.md)."""
    text = (Path(__file__).resolve().parent.parent / "docs" / "guide" /
            "configuration.md").read_text()
    section = text[text.index("## Plant parameters, expressions and units"):]
    block = section[section.index("```yaml\n") + 8:section.index("```\n", 10)]
    cfg = loads_config(block + "design: {controller: {ac_degree: 1, ac_fixed_factor: [1, 0], "
                       "bc_degree: 2}, gammas: [2.5, 2, 2], tau: 2}\n")
    assert dict(cfg.verify.perturbations) == {"k": 0.3, "c": 0.3}
    assert cfg.report.perturbations == (("k", 0.3), ("c", 0.3), ("m", 0.1))
    pl = build_plant(cfg.plant)
    assert pl.tf is not None and pl.tf[0] == (1, Fraction(2, 5), 4) and pl.units["x"] == "m"


def test_a_user_plant_with_r50_like_names_plots_its_own_signals() -> None:
    """The R-50's u, theta, w selection is not applied to a user plant that has such names."""
    from cdmgen.report.study import plot_signals

    text = SERVO.replace("[angle, rate]", "[u, w]").replace("[angle]", "[u]").replace(
        "units: {angle: rad, rate: rad/s, volts: V}", "units: {u: rad}")
    v = load_variants(loads_config(text))[0]
    assert plot_signals(v) == ["u"]
