"""The mission on the nonlinear 6-DOF R-50 (issue 18 item 6): phases, the turn, the envelope.

The bundled examples/r50_mission.yaml (its build is the session's ``mission_build``) flies a
short mission of its own here: hover, accelerate, a 90 deg turn, with its servos, sensors and
gusts and a theta failure, the generated C in the loop against the reference flight, bit for
bit. The whole mission (15,500 steps) is ``cdmgen verify examples/r50_mission.yaml``'s.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cdmgen.build_supervisor import SupervisorBuild
from cdmgen.config.core import load_config, loads_config
from cdmgen.config.supervisor import PHASES, MissionSpec, PhaseSpec
from cdmgen.errors import ConfigError
from cdmgen.verify.compile import CModule, load
from cdmgen.verify.mission import fly, mission_failures
from cdmgen.verify.mission_checks import envelope_failures, flight_figures
from cdmgen.verify.mission_flight import fly_mission
from cdmgen.verify.mission_plant import (
    phases,
    plant_family,
    speed_reference,
    yaw_rate_reference,
)

from .conftest import CASES, EXAMPLES, run_cli

pytestmark = pytest.mark.xdist_group("mission_nonlinear")

MISSION = (EXAMPLES / "r50_mission.yaml").read_text()
LON = (CASES / "supervisor_lon.yaml").read_text()
#: the short mission the suite flies: 23 s, a 90 deg turn right, theta lost for 1 s
SHORT = """    phases:
      - {name: hover, duration: 1}
      - {name: accelerate, duration: 8, speed: 15}
      - {name: turn, duration: 12, turn: 90, ramp: 3}
      - {name: cruise, duration: 2}
    failures:
      - {signal: theta, phase: accelerate, at: 2, length: 1}
"""


def _mission_text(text: str, mission: str) -> str:
    """The example with its ``phases:`` and ``failures:`` replaced by ``mission``."""
    a = text.index("    phases:\n")
    b = text.index("    # What the flight must stay within")
    return text[:a] + mission + text[b:]


def _with(sb: SupervisorBuild, text: str) -> SupervisorBuild:
    """``sb`` with the config of ``text`` (the mission differs; the modes' designs do not)."""
    return dataclasses.replace(sb, config=loads_config(text, "mission.yaml"))


@pytest.fixture(scope="module")
def short(mission_build: SupervisorBuild) -> SupervisorBuild:
    return _with(mission_build, _mission_text(MISSION, SHORT))


@pytest.fixture(scope="module")
def mod(short: SupervisorBuild, tmp_path_factory: pytest.TempPathFactory) -> CModule:
    """The example's generated C, compiled."""
    tmp = tmp_path_factory.mktemp("mission6dof")
    src = tmp / "src"
    src.mkdir()
    for name, text in short.files.items():
        (src / name).write_text(text)
    return load(src, short.ir.name, tmp / "obj")


@pytest.fixture(scope="module")
def flown(short: SupervisorBuild, mod: CModule) -> Any:
    """The short mission with the generated C in the loop (verify's flight)."""
    return fly(short, mod, plant_family(short))


@pytest.fixture(scope="module")
def ref_flight(short: SupervisorBuild) -> Any:
    """The short mission flown by the reference (wcet's, PIL's and the report's flight)."""
    return fly_mission(short)


# ---------------------------------------------------------------- config


@pytest.mark.parametrize(("old", "new", "key", "why"), [
    ("      - {name: cruise_turned, duration: 10}",
     "      - {name: turn, duration: 10}", "supervisor.mission.phases[4].name", "named twice"),
    ("{name: turn, duration: 30, turn: 120, ramp: 5}",
     "{name: turn, duration: 30, turn: 120, ramp: 16}", "supervisor.mission.phases[3].ramp",
     "at most 15 s"),
    ("{name: turn, duration: 30, turn: 120, ramp: 5}",
     "{name: turn, duration: 30, turn: 0, ramp: 5}", "supervisor.mission.phases[3].turn",
     "not 0"),
    ("    plant: nonlinear\n", "    plant: nonlinear\n    speed: 15\n",
     "supervisor.mission.speed", "not both"),
    ("    plant: nonlinear\n", "    plant: sixdof\n", "supervisor.mission.plant",
     "choose from linear, nonlinear"),
    ("      pinned: 0.5\n", "      pinned: -1\n", "supervisor.mission.envelope.pinned", ""),
    ("      max_abs: {phi: 0.5236, theta: 0.5236}",
     "      max_abs: [phi, theta]", "supervisor.mission.envelope.max_abs", "must map"),
    ("      - {signal: theta, phase: cruise, at: 5, length: 3}",
     "      - {signal: theta, phase: decelerate_now, at: 5, length: 3}",
     "supervisor.mission.failures[1].phase", ""),
])
def test_mission_config_errors_name_file_line_key(old: str, new: str, key: str, why: str,
                                                  tmp_path: Path) -> None:
    """Bad input in the phases and the envelope: one line naming file:line:key, exit 2."""
    assert old in MISSION
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(MISSION.replace(old, new, 1))
    with pytest.raises(ConfigError) as e:
        load_config(cfg)
    msg = str(e.value)
    assert key in msg and why in msg, msg
    assert msg.startswith(f"{cfg}:"), msg
    res = run_cli("design", cfg)
    assert res.code == 2 and key in res.err and "Traceback" not in res.err, res.err


def test_the_short_form_is_unchanged() -> None:
    """The old mission form (speed, hover, ramp, cruise) flies the same five phases and the
    same speed reference as before the phases existed (the formula of then, recomputed)."""
    m = load_config(CASES / "supervisor_lon.yaml").supervisor.mission  # type: ignore[union-attr]
    assert not m.phase_list and m.plant == "linear" and not m.turns
    assert tuple(p.name for p in m.phases) == PHASES
    h, r, c = m.hover, m.ramp, m.cruise
    edges = [0.0, h, h + r, h + r + c, h + 2 * r + c, 2 * h + 2 * r + c]
    assert [m.phase_times()[p] for p in PHASES] == list(itertools.pairwise(edges))
    assert m.duration == 2 * h + 2 * r + c
    t = np.arange(round(m.duration / 0.01)) * 0.01
    old = m.speed * (np.clip((t - h) / r, 0.0, 1.0) - np.clip((t - h - r - c) / r, 0.0, 1.0))
    assert np.array_equal(speed_reference(m, t), old)
    assert not np.any(yaw_rate_reference(m, t))


def test_the_turn_reference_integrates_to_the_turn() -> None:
    """A turn's yaw-rate reference is a trapezoid whose integral over its phase is the turn;
    a speed phase ramps from the speed before it."""
    m = MissionSpec(phase_list=(PhaseSpec("a", 10.0, speed=15.0, ramp=5.0),
                                PhaseSpec("b", 30.0, turn=90.0, ramp=5.0),
                                PhaseSpec("c", 20.0, turn=-45.0, ramp=10.0),
                                PhaseSpec("d", 10.0, speed=5.0, ramp=10.0)))
    dt = 0.001
    t = np.arange(round(m.duration / dt)) * dt
    r = yaw_rate_reference(m, t)
    sel_b = (t >= 10) & (t < 40)
    sel_c = (t >= 40) & (t < 60)
    assert math.isclose(np.sum(r[sel_b]) * dt, math.radians(90), rel_tol=1e-3)
    assert math.isclose(np.sum(r[sel_c]) * dt, math.radians(-45), rel_tol=1e-3)
    assert math.isclose(float(np.max(r)), math.radians(90) / 25, rel_tol=1e-9)
    assert not np.any(r[t < 10]) and not np.any(r[t >= 60])
    u = speed_reference(m, t)
    assert u[0] == 0.0
    assert math.isclose(u[round(2.5 / dt)], 7.5) and u[round(30 / dt)] == 15.0
    assert math.isclose(u[round(65 / dt)], 10.0) and u[-1] < 15.0


# ---------------------------------------------------------------- the flight


def test_the_nonlinear_mission_is_bit_exact_and_turns(short: SupervisorBuild, flown: Any,
                                                      ref_flight: Any) -> None:
    """The short mission on the 6-DOF R-50 in gusts: the C and the reference bit for bit at
    every step, the plant named, the heading turned by 90 deg within 30, the theta failure
    flown in its q-loop mode, the attitude within 30 deg; the reference flight (wcet's,
    PIL's, the report's) flies the same plant to the same bits."""
    assert flown.bit_exact, flown.first_mismatch
    assert flown.steps == 2300 and not flown.failures, flown.failures
    assert flown.nonlinear and flown.plant.startswith("nonlinear 6-DOF R-50 (rigid-body "
                                                      "nonlinear, linear aerodynamics")
    assert "Dryden gusts" in flown.plant and "servos on 4 command(s)" in flown.plant
    fig = flight_figures(short, plant_family(short).outputs, flown.y, flown.cmd, flown.pose)
    assert [t.phase for t in fig.turns] == ["turn"]
    assert abs(fig.turns[0].flown_deg - 90.0) <= 30.0, fig.turns   # the example's bound
    assert fig.heading_change_deg is not None and fig.heading_change_deg >= 60
    assert envelope_failures(fig) == [] and 0 < fig.max_abs["theta"] < 0.5236
    assert fig.track is not None and fig.track["north_ft"] > 10 and fig.track["east_ft"] > 10
    names = [m.name for m in short.ir.modes]
    assert "hover_q" in {names[k] for k in flown.modes}
    ref = ref_flight
    assert ref.mismatch == "" and ref.steps == flown.steps and ref.plant == flown.plant
    for a, b in ((ref.y, flown.y), (ref.pose, flown.pose), (ref.cmd, flown.cmd)):
        assert np.array_equal(np.array(a).view(np.uint64), np.array(b).view(np.uint64))


def test_a_calm_mission_differs_from_the_gusty_one(short: SupervisorBuild, flown: Any) -> None:
    """The gusts and the noise reach the plant (the same flight without them is another)."""
    calm = _with(short, re.sub(r"\n  turbulence: .*\n", "\n", _mission_text(MISSION, SHORT)))
    fl = fly_mission(calm, max_steps=300)
    assert "calm air" in fl.plant
    assert not np.array_equal(np.array(fl.pose), np.array(flown.pose[:300]))


def test_the_envelope_fails_loudly(short: SupervisorBuild, flown: Any) -> None:
    """A flight beyond a bound fails: an attitude bound below what the flight reached, a
    heading error tighter than the turn flew, a command at its limit longer than stated
    (and not when shorter)."""
    text = _mission_text(MISSION, SHORT)
    tight = _with(short, text.replace("max_abs: {phi: 0.5236, theta: 0.5236}",
                                      "max_abs: {theta: 0.02}").replace(
        "heading_error: 30", "heading_error: 0.001"))
    fails = mission_failures(tight, flown, [])
    assert any("left its envelope: |theta| reached" in f and "bound 0.02" in f
               for f in fails), fails
    assert any("the turn of phase turn changed the heading by" in f for f in fails), fails
    assert not any("|phi|" in f for f in fails)
    fam = plant_family(short)
    cmd = [list(c) for c in flown.cmd]
    for k in range(100, 160):   # d_lon held at its upper limit for 0.6 s
        cmd[k][0] = 1.0
    fig = flight_figures(short, fam.outputs, flown.y, cmd, flown.pose)
    assert fig.pinned_s["d_lon"] == pytest.approx(0.6)
    assert any("command d_lon sat at a limit for 0.6 s" in f for f in envelope_failures(fig))
    for k in range(150, 160):
        cmd[k][0] = flown.cmd[k][0]
    fig = flight_figures(short, fam.outputs, flown.y, cmd, flown.pose)
    assert fig.pinned_s["d_lon"] == pytest.approx(0.5) and envelope_failures(fig) == []


def test_a_bound_on_an_output_the_plant_lacks_is_located(short: SupervisorBuild,
                                                         flown: Any) -> None:
    bad = _with(short, _mission_text(MISSION, SHORT).replace(
        "max_abs: {phi: 0.5236, theta: 0.5236}", "max_abs: {psi: 1.0}"))
    with pytest.raises(ConfigError) as e:
        mission_failures(bad, flown, [])
    assert "supervisor.mission.envelope.max_abs.psi" in str(e.value)
    assert "not an output of the mission plant" in str(e.value)


def test_the_phases_of_the_example(mission_build: SupervisorBuild) -> None:
    """examples/r50_mission.yaml: the 6-DOF plant, at least 10,000 steps, a 120 deg turn in
    forward flight and back, both theta failures inside their phases."""
    m = mission_build.config.supervisor.mission  # type: ignore[union-attr]
    assert m.plant == "nonlinear" and round(m.duration / mission_build.ir.sample_time) >= 10000
    turns = [p.turn for p in m.phases if p.turn is not None]
    assert turns == [120.0, -120.0]
    assert m.envelope.stated and m.envelope.pinned == 0.5
    times = {p.name: (p.start, p.end) for p in phases(m)}
    assert times["turn"][0] > 20 and times["hover_again"][1] == m.duration


@pytest.fixture(scope="module")
def lon() -> SupervisorBuild:
    from cdmgen.build_supervisor import build_supervisor

    return build_supervisor(load_config(CASES / "supervisor_lon.yaml"))


def _lon_mission(mission: str) -> str:
    return LON[:LON.index("  mission:\n")] + "  mission:\n" + mission \
        + LON[LON.index("discretization:"):]


def test_a_linear_mission_with_a_turn_needs_a_yaw_rate_reference(lon: SupervisorBuild
                                                                 ) -> None:
    """supervisor_lon.yaml has no r_ref: a turn in its mission is refused, located."""
    sb = _with(lon, _lon_mission("    phases:\n      - {name: hover, duration: 5}\n"
                                 "      - {name: go, duration: 10, speed: 15, turn: 30}\n"))
    with pytest.raises(ConfigError) as e:
        fly_mission(sb, max_steps=10)
    assert "supervisor.mission.phases[1].turn" in str(e.value) and "r_ref" in str(e.value)


def test_the_envelope_of_a_linear_mission_applies_when_stated(lon: SupervisorBuild) -> None:
    """A linear mission of before (no envelope) keeps its verdict: its attitude and pinned
    commands unchecked, said so; stated, the envelope checks it like the 6-DOF one."""
    from cdmgen.verify.mission_checks import UNCHECKED

    fl = fly_mission(lon)
    outputs = plant_family(lon).outputs
    fig = flight_figures(lon, outputs, fl.y, fl.cmd, fl.pose)
    assert fig.bounds == () and UNCHECKED in fig.notes and envelope_failures(fig) == []
    assert fig.heading_change_deg is None and fig.track is None and not fl.pose
    mission = LON[LON.index("  mission:\n") + len("  mission:\n"):LON.index("discretization:")]
    stated = _with(lon, _lon_mission(mission + "    envelope: {max_abs: {theta: 0.001}}\n"))
    fig = flight_figures(stated, outputs, fl.y, fl.cmd, fl.pose)
    assert fig.bounds == (("theta", 0.001),) and fig.max_abs["theta"] > 0.001
    assert any("|theta| reached" in f for f in envelope_failures(fig))


def test_the_report_draws_the_ground_track_and_the_heading(short: SupervisorBuild,
                                                           ref_flight: Any) -> None:
    """report's track.png: north against east from the pose, the heading flown and the
    commanded one (the integral of r_ref, 90 deg at the end of the short mission)."""
    from cdmgen.report.figures import save
    from cdmgen.report.mission import track_figure

    png, data = save(track_figure(short, ref_flight))
    assert png.startswith(b"\x89PNG")
    pose = np.array(ref_flight.pose)
    north = data["r50_mission: ground track | north [ft]: ground track"]
    assert np.array_equal(north, pose[:, 0] - pose[0, 0])
    head = data["r50_mission: heading | heading change [deg]: psi - psi(0)"]
    psi = np.degrees(np.unwrap(pose[:, 5]))
    assert np.array_equal(head, psi - psi[0])
    cmd = data["r50_mission: heading | heading change [deg]: commanded (integral of r_ref)"]
    assert cmd[0] == 0.0 and abs(cmd[-1] - 90.0) < 0.1
    assert abs(head[-1] - 90.0) <= 30.0


def test_a_diverging_vehicle_fails_the_mission(short: SupervisorBuild, mod: CModule) -> None:
    """The mission's 6-DOF vehicle with a pitch moment per speed of 1e150 (Mu: the designs
    unchanged, the plant flown not theirs) overflows: the flight stops at the first step
    whose state is not finite and the mission fails, saying so."""
    text = _mission_text(MISSION, SHORT)
    for old in ("subsystem: full}", "subsystem: full, trim: {u0: 15}}"):
        assert old in text
        text = text.replace(old, old[:-1].replace("full", "full, parameters: {Mu: 1.0e+150}")
                            + "}")
    bad = _with(short, text)
    run = fly(bad, mod, plant_family(short))
    assert run.steps < 2300 and run.failures
    assert run.failures[-1] == f"the plant is not finite from step {run.steps - 1}: it diverged"
    assert run.failures[-1] in mission_failures(bad, run, [])


def test_a_lane_of_the_6dof_plant_equals_its_single_run(short: SupervisorBuild,
                                                        flown: Any) -> None:
    """The mission's 6-DOF plant side over lanes (the batch path of the mission's Monte Carlo):
    each lane, with its own noise and gust stream, equals the single run of that stream bit
    for bit, driven by the same commands (the short flight's)."""
    from cdmgen.verify.mission_env import mission_environment
    from cdmgen.verify.mission_vehicle import SixDofPlant, sixdof_model

    fam = plant_family(short)
    env = mission_environment(short, fam)
    model = sixdof_model(short)
    t = short.ir.sample_time
    y_idx = [fam.outputs.index(s) for s in short.ir.meas_names]
    u_idx = [fam.inputs.index(c) for c in short.ir.cmd_names]
    seeds = [5, 6, 7]
    batch = SixDofPlant(model, fam.c, env, t, lanes=3, lane_seeds=seeds)
    singles = [SixDofPlant(model, fam.c, env, t, lanes=1, lane_seeds=[s]) for s in seeds]
    for k in range(400):
        u = np.zeros((len(fam.inputs), 3))
        u[u_idx, :] = np.array(flown.cmd[k])[:, None]
        got = [batch.output(), batch.measure(batch.output()[y_idx]), batch.pose()]
        batch.advance(u)
        for i, one in enumerate(singles):
            want = [one.output(), one.measure(one.output()[y_idx]), one.pose()]
            one.advance(u[:, i:i + 1])
            for g, w in zip(got, want, strict=True):
                assert np.array_equal(np.asarray(g)[:, i].view(np.uint64),
                                      np.asarray(w)[:, 0].view(np.uint64)), (k, i)
    assert batch.finite()
    assert not np.array_equal(batch.pose()[:, 0], batch.pose()[:, 1])   # the streams differ


def test_the_compiled_6dof_lanes_equal_the_numpy_lanes(short: SupervisorBuild,
                                                       flown: Any) -> None:
    """``c_runtime/sixdof_lanes.c`` (the batch mission's plant) is the numpy lanes' twin: with
    per-lane parameter draws, the servos' rate limits, gusts, the omega x I omega terms and
    lanes that are not a multiple of its chunk, every output, pose and servo state of every
    lane equals the numpy path's bit for bit over 300 periods, driven hard (the flight's
    commands scaled up to work the rate limits). Without the terms the C would differ: a
    plant with one derivative moved differs (the comparison can fail)."""
    from cdmgen.plant import sixdof
    from cdmgen.verify.mission_env import mission_environment
    from cdmgen.verify.mission_vehicle import SixDofPlant, sixdof_model

    fam = plant_family(short)
    env = mission_environment(short, fam)
    base = sixdof_model(short)
    n = 11
    rng = np.random.default_rng(3)
    p = dict(base.p)
    for k in ("Mu", "Lv", "Yv", "Xu", "Nr", "tau_f"):
        p[k] = float(p[k]) * (1.0 + 0.3 * rng.uniform(-1, 1, n))
    t = short.ir.sample_time
    u_idx = [fam.inputs.index(c) for c in short.ir.cmd_names]
    for inertia in (None, (0.7, 1.9, 2.1)):
        model = sixdof.SixDof(p=p, inertia=inertia)
        a = SixDofPlant(model, fam.c, env, t, lanes=n, lane_seeds=range(n))
        b = SixDofPlant(model, fam.c, env, t, lanes=n, lane_seeds=range(n), compiled=True)
        assert b._c is not None and a._c is None
        for k in range(300):
            u = np.zeros((len(fam.inputs), n))
            u[u_idx, :] = 4.0 * np.array(flown.cmd[k])[:, None] * rng.uniform(0.5, 1.5, n)
            for got, want in ((b.output(), a.output()), (b.pose(), a.pose()),
                              (np.array(b._sy), np.array(a._sy))):
                assert np.array_equal(got.view(np.uint64), want.view(np.uint64)), k
            a.advance(u)
            b.advance(u)
        assert a.finite() and b.finite()
    moved = dict(p, Mu=p["Mu"] * (1 + 1e-12))
    c = SixDofPlant(sixdof.SixDof(p=moved), fam.c, env, t, lanes=n, lane_seeds=range(n),
                    compiled=True)
    d = SixDofPlant(sixdof.SixDof(p=p), fam.c, env, t, lanes=n, lane_seeds=range(n),
                    compiled=True)
    for k in range(50):
        u = np.zeros((len(fam.inputs), n))
        u[u_idx, :] = np.array(flown.cmd[k])[:, None]
        c.advance(u)
        d.advance(u)
    assert not np.array_equal(c.output(), d.output())


# ---------------------------------------------------------------- the Monte Carlo


def test_a_lane_of_the_batch_mission_on_the_6dof_is_verify_s_flight(
        short: SupervisorBuild, mod: CModule, flown: Any) -> None:
    """The Monte Carlo's path (N lanes of the compiled 6-DOF plant, the supervisor's C per
    step for every lane, the batch reference replaying every step, the shaper and the turn
    included): bit-exact, and with the nominal vehicle and seed 0 a lane is verify's flight
    bit for bit, its turn measured as verify measures it."""
    from cdmgen.verify.mission_batch import fly_batch
    from cdmgen.verify.mission_vehicle import sixdof_lanes

    fam = plant_family(short)
    six = sixdof_lanes(short, fam, 3, None, [11, 0, 12], compiled=True)
    assert six.plant._c is not None
    mb = fly_batch(short, mod, six, envelope_outputs=["phi", "theta"], record=[1],
                   sensors=six.measure, heading=six.heading)
    assert mb.bit_exact and mb.steps == flown.steps == 2300, mb.describe(int(mb.mismatched[0]))
    assert mb.plant == flown.plant
    for got, want in ((mb.recorded["y"][:, :, 0], flown.y), (mb.recorded["cmd"][:, :, 0],
                                                             flown.cmd)):
        assert np.array_equal(got.view(np.uint64), np.array(want, dtype=float).view(np.uint64))
    assert list(mb.recorded["mode"][:, 0]) == flown.modes
    fig = flight_figures(short, fam.outputs, flown.y, flown.cmd, flown.pose)
    assert mb.figures.turn_deg.shape == (1, 3)
    assert math.isclose(mb.figures.turn_deg[0, 1], fig.turns[0].flown_deg, rel_tol=1e-12)
    assert not np.isclose(mb.figures.turn_deg[0, 0], mb.figures.turn_deg[0, 1])
    assert math.isclose(mb.figures.max_abs["theta"][1], fig.max_abs["theta"], rel_tol=1e-12)


def test_the_monte_carlo_of_the_nonlinear_mission(short: SupervisorBuild,
                                                  mod: CModule) -> None:
    """cdmgen's Monte Carlo of the example's mission on the 6-DOF R-50: each lane its own
    derivative draws and noise and gust seeds, bit-exact, the turn judged; deterministic; a
    heading bound no lane can meet fails every lane, naming the turn (the check can fail)."""
    from cdmgen.config.supervisor import EnvelopeSpec
    from cdmgen.report.mission_mc import mission_monte_carlo
    from cdmgen.verify.envelope import judge

    mc = mission_monte_carlo(short, 5, mod=mod)
    b = mc.batch
    assert b.bit_exact and b.lanes == 5 and b.steps == 2300
    assert b.plant.startswith("nonlinear 6-DOF R-50")
    assert set(mc.values) == {"Mu", "Lv", "Yv"} and mc.turns == (("turn", 90.0),)
    assert b.figures.turn_deg.shape == (1, 5)
    assert np.all(np.abs(b.figures.turn_deg - 90.0) < 45.0), b.figures.turn_deg
    assert len({round(float(x), 9) for x in b.figures.turn_deg[0]}) == 5   # lanes differ
    rows = [r[0] for r in mc.table().rows]
    assert "turn turn: heading change [deg]" in rows
    again = mission_monte_carlo(short, 5, mod=mod)
    assert np.array_equal(again.batch.figures.turn_deg, b.figures.turn_deg)
    assert np.array_equal(again.verdict.usage, mc.verdict.usage)
    env = dataclasses.replace(short.config.supervisor.mission.envelope,  # type: ignore[union-attr]
                              heading_error=0.01)
    assert isinstance(env, EnvelopeSpec)
    v = judge(short, b, plant_family(short).outputs, env)
    assert not v.completed.any()
    assert all("the turn of phase turn changed the heading" in r for r in v.reasons)
