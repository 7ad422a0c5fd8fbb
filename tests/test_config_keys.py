"""The config key registry (cdmgen/config/keys.py) and the reference rendered from it.

The loader takes its allowed keys from the registry (Node.mapping() asks it), so a key it
accepts is registered by construction; these tests check the other directions: every key the
bundled examples and the test cases use resolves in the registry, every entry is read by the
loader (no dead entry), every entry is complete and the table is in order, the literal
defaults agree with the dataclasses', and the reference page lists every key.
"""

from __future__ import annotations

import ast
import math
from dataclasses import fields, is_dataclass
from pathlib import Path

import pytest
import yaml

from cdmgen.config import keys as K
from cdmgen.config.codegen import (
    CodegenSpec,
    DiscretizationSpec,
    RealizeSpec,
    ReportSpec,
    TargetSpec,
    VerifySpec,
)
from cdmgen.config.core import ROOT_KEYS, ControllerStructure, LqrSpec, load_config, loads_config
from cdmgen.config.keydoc import code, render, write
from cdmgen.config.schema import Node
from cdmgen.config.supervisor import MissionSpec
from cdmgen.config.yamlsrc import load
from cdmgen.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = sorted((ROOT / "examples").glob("*.yaml")) + sorted((ROOT / "tests" / "cases")
                                                              .glob("*.yaml"))

# keys that no bundled example or test case gives; each snippet must load
SNIPPETS = {
    "state_space": """
name: ss_every_key
allow_unstable: true
plant:
  state_space:
    A: [[0, 1], [-k/m, -c/m]]
    B: [[0], [1/m]]
    C: [[1, 0], [0, 1]]
    D: [[0], [0]]
    states: [x, v]
    inputs: [f]
    outputs: [x, v]
    trim: {u0: 0, v0: 0, w0: 0}
  parameters: {m: 1.0, c: 0.4, k: 4.0}
  units: {x: m, f: N}
design:
  input: f
  outputs: [x, v]
  controller: {ac_degree: 1, ac_fixed_factor: [1, 0], bc_degree: [1, 0],
               bc_fixed_factor: [[1], [1]]}
  target: [1, 6, 12, 8]
  match: [0, 1, 2]
realize:
  derivatives: {x: v}
  derivative_filter: 0.01
discretization: {method: tustin, sample_time: 0.01, prewarp: 2.0, computation_delay: true}
codegen: {anti_windup: back_calculation, tracking_time: 0.5, selftest_steps: 8}
verify:
  disturbance: {input: f}
  random_steps: 100
  sensors: {x: {bias: 0.0, quantum: 0.001}}
  turbulence: {altitude: 100}
  saturation_step: 0.5
  seed: 7
target: {cpu_hz: 168e6, rate_hz: 100, cflags: [-O2]}
""",
    "simo_lqr": """
plant:
  transfer_function: {num_rows: [[1], [1, 0]], den: [1, 2, 1], input: u, outputs: [y, dy]}
design:
  method: lqr
  lqr: {observer: poles, factor: 5}
""",
    "builtin_trim": """
plant: {builtin: r50, trim: {u0: 10, v0: 1, w0: 0.5}}
design: {input: d_lon, outputs: [u, theta, w], gammas: [2.5, 2, 2, 2, 2], tau: 2}
""",
    # the mission's Monte Carlo keys (docs/guide/monte_carlo.md) on the supervisor test case
    "mission_envelope": (ROOT / "tests" / "cases" / "supervisor_lon.yaml").read_text().replace(
        "  mission:\n", "  mission:\n    monte_carlo: 200\n    envelope: {max_abs: {theta: "
        "0.4}, pinned: 2, end_speed_share: 0.1, required: 0.95}\n"),
    "requirements": """
plant: {builtin: r50}
design: {input: d_lon, outputs: [u, theta, w], gammas: [2.5, 2, 2, 2, 2], tau: 2}
requirements:
  least_damping: 0.4
  gain_margin_db: [-4.5, 6]
  phase_margin_deg: 45
  disk_margin: 0.5
  delay_margin_s: 0.02
  corners: {least_damping: 0.3, gain_margin_db: 4.5, phase_margin_deg: 35, disk_margin: 0.4,
            delay_margin_s: 0.01}
""",
    "tune": """
plant: {builtin: r50}
design: {input: d_lon, outputs: [u, theta, w], gammas: [2.5, 2, 2, 2, 2], tau: 2,
         fixed: {k2: 0}}
tune:
  loops:
    d_lon: {ac_degree: [0, 1], bc_degree: [[1, 1], [1, 2], [0, 0]], gammas: [1.5, 5],
            tau: [1, 4], fixed: {k2: [-0.1, 0.1]}}
    d_col: {hold: true}
""",
}


def _configs() -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = [(str(p.relative_to(ROOT)), load(p).data) for p in CONFIGS]
    out += [(f"snippet {k}", yaml.safe_load(v)) for k, v in SNIPPETS.items()]
    return out


def _walk(data: object, parts: tuple[str | int, ...], found: dict[tuple, str]) -> None:
    """Every key path of a document, down to values the registry describes as a whole."""
    if isinstance(data, list):
        for i, v in enumerate(data):
            _walk(v, (*parts, i), found)
    elif isinstance(data, dict):
        try:
            K.allowed(parts)
        except LookupError:
            return  # a mapping whose keys are the user's (codegen.limits, plant.parameters)
        for k, v in data.items():
            key = K.resolve((*parts, k))
            found[(*parts, k)] = key.path if key is not None else ""
            if key is not None:
                _walk(v, (*parts, k), found)


# --------------------------------------------------------------------------- the table


def test_every_entry_is_complete():
    for k in K.KEYS:
        for name in ("path", "type", "default", "unit", "meaning"):
            assert getattr(k, name).strip(), (k.path, name)


@pytest.mark.parametrize("field", ["type", "default", "unit", "meaning"])
def test_an_entry_without_a_field_fails(field):
    given = {"path": "verify.example", "type": "number", "default": "1", "unit": "s",
             "meaning": "An example."}
    assert K.Key(**given).unit == "s"
    with pytest.raises(ValueError, match=f"field '{field}' must be a non-empty string"):
        K.Key(**{**given, field: ""})
    with pytest.raises(ValueError, match=f"field '{field}'"):
        K.Key(**{**given, field: "   "})
    with pytest.raises(TypeError):
        K.Key(**{k: v for k, v in given.items() if k != field})


@pytest.mark.parametrize(("table", "message"), [
    (("a", "a.x", "a.x"), "listed twice"),
    (("a", "a.y", "a.x"), "out of order"),
    (("a", "b", "a.x"), "split"),
    (("a.x",), "starts with the entry 'a'"),
    (("a", "a.x.y"), "its mapping 'a.x' is not listed"),
])
def test_check_refuses_a_bad_table(table, message):
    keys = tuple(K.Key(p, "number", "1", "1", "M.") for p in table)
    with pytest.raises(ValueError, match=message):
        K.check(keys)
    bad_alias = (K.Key("a", "mapping", "-", "-", "M.", same_as="b"),)
    with pytest.raises(ValueError, match="same_as 'b' is not listed"):
        K.check(bad_alias)


def test_the_registry_table_is_in_order():
    K.check(K.KEYS)  # at import too; here so that a failure names this test
    assert K.allowed(()) == ROOT_KEYS


def test_resolution_of_paths():
    assert K.resolve(("design", "loops", 0, "gammas")).path == "design.gammas"
    assert K.resolve(("conditions", "hover", "design", "loops", 2, "lqr", "q")).path == \
        "design.lqr.q"
    assert K.resolve(("supervisor", "modes", 1, "design", "tau")).path == "design.tau"
    assert K.resolve(("supervisor", "transitions", 3, "guard", "signal")).path == \
        "supervisor.transitions[].guard.signal"
    assert K.resolve(("plant", "state_space", "trim", "u0")).path == "plant.trim.u0"
    # a loop holds no loops; a user-named key of a whole-value mapping is not a config key
    assert K.resolve(("design", "loops", 0, "loops")) is None
    assert "loops" not in K.allowed(("design", "loops", 0))
    assert "loops" in K.allowed(("conditions", "hover", "design"))
    assert K.resolve(("codegen", "limits", "d_lon")) is None
    assert K.resolve(("design", "gamas")) is None
    with pytest.raises(LookupError, match=r"cdmgen/config/keys\.py"):
        K.allowed(("codegen", "limits"))


# --------------------------------------------------------------------------- vs the loader


def test_every_key_the_examples_and_cases_use_is_registered():
    checked = 0
    for name, data in _configs():
        found: dict[tuple, str] = {}
        _walk(data, (), found)
        unknown = [".".join(map(str, p)) for p, key in found.items() if not key]
        assert not unknown, f"{name}: keys not in cdmgen/config/keys.py: {unknown}"
        checked += len(found)
    # the walk reached the nested keys (a walk that stopped at the top would pass empty)
    assert checked > 500


def test_the_walk_sees_an_unregistered_key():
    found: dict[tuple, str] = {}
    _walk({"design": {"loops": [{"gammas": [2], "gamas": [2]}]}}, (), found)
    assert found[("design", "loops", 0, "gammas")] == "design.gammas"
    assert found[("design", "loops", 0, "gamas")] == ""


def test_an_unregistered_key_is_refused_by_the_loader():
    text = SNIPPETS["builtin_trim"] + "verify: {doublet: {amplitud: 1}}\n"
    with pytest.raises(ConfigError, match=r"verify\.doublet\.amplitud: unknown key; did you "
                                          r"mean 'amplitude'\?"):
        loads_config(text)


def test_no_registry_entry_is_dead(monkeypatch):
    # every entry is read by the loader from a document that gives it, on the examples, the
    # test cases and the snippets above (each of which loads)
    read: set[str] = set()
    child, has = Node.child, Node.has

    def note(node: Node, key: str) -> None:
        trail = K.trail((*node.parts, key))
        if trail:
            read.update(k.path for k in trail)

    def spy_child(self: Node, key: str, required: bool = False) -> Node | None:
        got = child(self, key, required)
        if got is not None:
            note(self, key)
        return got

    def spy_has(self: Node, key: str) -> bool:
        got = has(self, key)
        if got:
            note(self, key)
        return got

    monkeypatch.setattr(Node, "child", spy_child)
    monkeypatch.setattr(Node, "has", spy_has)
    for p in CONFIGS:
        load_config(p)
    for name, text in SNIPPETS.items():
        loads_config(text, f"{name}.yaml")
    dead = [k.path for k in K.KEYS if k.path not in read]
    assert not dead, f"registry entries the loader never read: {dead}"


def test_mapping_takes_its_keys_from_the_registry():
    # no parser passes its own list of keys: Node.mapping() has no parameter, and the one
    # mapping of data-defined names (a builtin model's parameters) is the only keys_in call
    keys_in = []
    for path in sorted((ROOT / "cdmgen").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                if node.func.attr == "mapping" and path.name != "schema.py":
                    assert not node.args and not node.keywords, \
                        f"{path.name}:{node.lineno}: mapping() takes no list of keys"
                if node.func.attr == "keys_in":
                    keys_in.append((path.name, ast.unparse(node.args[0])))
    assert sorted(keys_in) == [("core.py", "PARAMETER_NAMES"),
                               ("schema.py", "keys.allowed(self.parts)")]


# --------------------------------------------------------------------------- defaults

SPECS = {
    "design.controller": ControllerStructure(),
    "design.lqr": LqrSpec(),
    "realize": RealizeSpec(),
    "discretization": DiscretizationSpec(),
    "codegen": CodegenSpec(),
    "report": ReportSpec(),
    "target": TargetSpec(),
    "supervisor.mission": MissionSpec(),
    "verify": VerifySpec(),
}
# verify's other defaults are placeholders until the build sizes them (the registry says so)
SIZED = {"verify.duration", "verify.perturbations", "verify.saturation_step"}


def test_literal_defaults_agree_with_the_dataclasses():
    compared = 0
    for section, spec in SPECS.items():
        names = {f.name for f in fields(spec)}
        for name, key in K.children(section).items():
            if name not in names or key.path in SIZED:
                continue
            value = getattr(spec, name)
            text = key.default
            if is_dataclass(value):
                continue  # a mapping of its own (verify.doublet: sized)
            if value is None or value == ():
                assert text.startswith("none") or value is None, (key.path, text, value)
                continue
            if isinstance(value, tuple) and all(isinstance(v, tuple) for v in value):
                continue  # (name, value) pairs: documented in words
            got = yaml.safe_load(text)
            if isinstance(value, tuple):
                assert isinstance(got, list) and [float(x) for x in got] == list(value), \
                    (key.path, text, value)
            elif isinstance(value, str):
                assert got == value, (key.path, text, value)
            else:
                assert isinstance(got, int | float) and math.isclose(got, value), \
                    (key.path, text, value)
            compared += 1
    assert compared >= 25


# --------------------------------------------------------------------------- the page


def test_the_reference_lists_every_key(tmp_path):
    page = render()
    assert page.startswith("# Configuration reference\n")
    for k in K.KEYS:
        assert f"| {code(k.path)} |" in page, k.path
    for section in K.allowed(()):
        assert f"## `{section}`" in page
    # the active characters of a cell are escaped: a type's alternatives stay in one cell
    row = next(line for line in page.splitlines() if line.startswith("| `discretization.method`"))
    assert row.count(" | ") == 4 and "tustin \\| zoh \\| matched" in row
    out = write(tmp_path / "ref" / "configuration.md")
    assert out.read_text("utf-8") == page
    mtime = out.stat().st_mtime_ns
    write(out)
    assert out.stat().st_mtime_ns == mtime  # unchanged text: not rewritten
