"""Property: no scenario input breaks the command line (hypothesis mutants of the shipped scenarios).

Each mutant is a shipped scenario with keys set to random values of random types (extreme floats,
NaN, huge integers, strings, lists, tables, values at and beside every bound), keys deleted,
unknown keys added, and sometimes ``--set`` overrides; it goes through ``cli.main`` in-process
with a short duration. Whatever the input: exit 0, 1 or 2, at most 3 lines on stderr, no
traceback, no ``error`` stop, and a metrics.json for every run that started.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import sys
import tempfile
import warnings
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from epivs_mj import cli
from epivs_mj.config import shipped
from epivs_mj.config.scenario import MAX_DURATION_S, schema_rows

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Longest simulated time of a mutant (s): a valid duration_s is capped to this.
DURATION_CAP_S = 0.6
#: Rendered mutants are slower (a renderer and a frame per period): shorter still.
RENDERED_CAP_S = 0.25

SHIPPED = {e.name: tomllib.loads(e.path.read_text()) for e in shipped.catalog() if e.kind == "scenario"}
# exact / points bases several times over, rendered ones once: most mutants run in milliseconds.
BASES = sorted(n for n, d in SHIPPED.items() if d.get("sensing") != "rendered") * 4 + \
    sorted(n for n, d in SHIPPED.items() if d.get("sensing") == "rendered")
ROWS = {row[0]: row for row in schema_rows()}
KEYS = sorted(ROWS)
NUMERIC = [k for k in KEYS if ROWS[k][1] in ("a number", "an integer")]
TABLES = sorted({k.split(".")[0] for k in KEYS if "." in k})

EXTREMES = [0.0, -0.0, 5e-324, -5e-324, 1e-308, 1e-12, 1e-6, 0.5, 1.0, -1.0, 7.0, 1e6, 1e12, 1e15,
            1e308, -1e308, 1.7976931348623157e308, math.inf, -math.inf, math.nan]
INTS = [0, 1, -1, 2, 7, 8, 2**31, 2**53 + 1, 2**63 - 1, -(2**63)]
WORDS = ["exact", "points", "rendered", "kinematic", "mujoco", "paper", "patterns", "auto",
         "magsac", "8point", "triangle", "e21", "", "x" * 300, "nan", "1e308", "\u00e9\n\t"]


def _near_bounds(key: str) -> st.SearchStrategy:
    """Values at and just beside the key's bounds, and inside them."""
    meta = _meta(key)
    pts = [meta[op] for op in ("gt", "ge", "lt", "le") if op in meta]
    if not pts:
        return st.sampled_from(EXTREMES)
    vals = []
    for b in pts:
        vals += [b, math.nextafter(b, math.inf), math.nextafter(b, -math.inf), b * 0.5, b * 2.0,
                 b + 1.0, b - 1.0]
    lo = max([meta[o] for o in ("gt", "ge") if o in meta], default=-1e3)
    hi = min([meta[o] for o in ("lt", "le") if o in meta], default=1e3)
    inside = st.floats(lo, hi, allow_nan=False) if lo < hi else st.just(lo)
    ints = [int(v) for v in vals if math.isfinite(v) and abs(v) < 2**62]
    return st.one_of(st.sampled_from(vals), st.sampled_from(ints or [0]), inside)


def _meta(key: str) -> dict:
    import dataclasses

    from epivs_mj.config.scenario import Scenario

    cls = Scenario
    *tables, name = key.split(".")
    for t in tables:
        cls = type({f.name: f for f in dataclasses.fields(cls)}[t].default_factory())
    return dict({f.name: f for f in dataclasses.fields(cls)}[name].metadata)


SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(EXTREMES),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.sampled_from(INTS),
    st.booleans(),
    st.text(max_size=6),
    st.sampled_from(WORDS),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(st.one_of(st.sampled_from(EXTREMES), st.floats(-2.0, 2.0), st.integers(-3, 3)),
             max_size=5),
    st.lists(SCALARS, max_size=3),
    st.dictionaries(st.sampled_from(["x", "z", "a"]), st.sampled_from(EXTREMES), max_size=2),
)
NAMES = st.one_of(st.sampled_from(["foo", "x ", "Start", "camera_", "latency", "__init__", ""]),
                  st.text(min_size=1, max_size=6))


@st.composite
def _set(draw) -> tuple:
    key = draw(st.sampled_from(KEYS))
    value = draw(st.one_of(_near_bounds(key), VALUES, _near_bounds(key)))
    return ("set", key, value)


@st.composite
def _set_extreme(draw) -> tuple:
    """A numeric key at an extreme or at a bound: the mutation every mutant has."""
    key = draw(st.sampled_from(NUMERIC))
    return ("set", key, draw(st.one_of(st.sampled_from(EXTREMES), _near_bounds(key))))


@st.composite
def _set_inside(draw) -> tuple:
    """A numeric key at a value inside its bounds: keeps a mutant running, to meet the others."""
    key = draw(st.sampled_from(NUMERIC))
    meta = _meta(key)
    lo = max([meta[o] for o in ("gt", "ge") if o in meta], default=-1e3)
    hi = min([meta[o] for o in ("lt", "le") if o in meta], default=1e3)
    value = draw(st.floats(lo, hi, allow_nan=False)) if ROWS[key][1] != "an integer" else \
        draw(st.integers(math.ceil(lo), math.floor(min(hi, 2**62))))
    return ("set", key, value)


MUTATION = st.one_of(
    _set(), _set(), _set_inside(), _set_inside(),
    st.tuples(st.just("delete"), st.integers(0, 200)),
    st.tuples(st.just("unknown"), st.sampled_from(["", *TABLES]), NAMES, SCALARS),
    st.tuples(st.just("table"), st.sampled_from(TABLES), SCALARS),
    st.tuples(st.just("override"), st.sampled_from([*KEYS, *TABLES, "start.x.y", "=", ""]),
              st.one_of(st.sampled_from(["1e308", "nan", "-inf", "[1,2]", "'rendered'", "{a=1}", "",
                                         "1e-300", "true", "'x'", "9" * 30]), st.text(max_size=6))),
)


def _paths(data: dict, prefix: tuple = ()) -> list[tuple]:
    out = []
    for k, v in data.items():
        out.append((*prefix, k))
        if isinstance(v, dict):
            out += _paths(v, (*prefix, k))
    return out


def _apply(data: dict, mutation: tuple, overrides: list[str]) -> None:
    kind = mutation[0]
    if kind == "set":
        *tables, name = mutation[1].split(".")
        node = data
        for t in tables:
            if not isinstance(node.get(t, {}), dict):
                return
            node = node.setdefault(t, {})
        node[name] = copy.deepcopy(mutation[2])
    elif kind == "delete":
        paths = _paths(data)
        if paths:
            *up, last = paths[mutation[1] % len(paths)]
            node = data
            for p in up:
                node = node[p]
            del node[last]
    elif kind == "unknown":
        _, table, name, value = mutation
        node = data.setdefault(table, {}) if table else data
        if isinstance(node, dict):
            node[name] = value
    elif kind == "table":
        data[mutation[1]] = mutation[2]
    else:
        overrides.append(f"{mutation[1]}={mutation[2]}")


def _cap_duration(data: dict) -> None:
    """A valid duration_s is cut to the cap; an invalid one stays, for the schema to refuse."""
    d = data.get("duration_s", 20.0)
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0.0 < d <= MAX_DURATION_S:
        return
    rendered = data.get("sensing") == "rendered"
    data["duration_s"] = min(float(d), RENDERED_CAP_S if rendered else DURATION_CAP_S)


def run_mutant(base: str, mutations: list[tuple], tmp: Path) -> tuple[int, str, Path]:
    """Run a mutant through ``cli.main`` in-process in ``tmp``; (exit code, stderr, run folder)."""
    data = copy.deepcopy(SHIPPED[base])
    overrides: list[str] = []
    for m in mutations:
        _apply(data, m, overrides)
    _cap_duration(data)
    path = tmp / "mutant.toml"
    path.write_text(tomli_w.dumps(data))
    out = tmp / "out"
    args = ["run", str(path), "--out", str(out), "--no-plots", "--quiet"]
    for o in overrides:
        args += ["--set", o]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = cli.main(args)  # an exception here is a traceback for the user: the test fails
    # What the user would see of the warnings: one two-line message per distinct place.
    shown = {(str(w.message), w.category, w.filename, w.lineno) for w in caught}
    text = err.getvalue() + "".join(warnings.formatwarning(*s[:4]) for s in shown)
    return rc, text, out


def check_outcome(rc: int, stderr: str, out: Path) -> None:
    lines = stderr.strip().splitlines()
    assert rc in (0, 1, 2), (rc, stderr)
    assert len(lines) <= 3, stderr
    assert "Traceback" not in stderr, stderr
    metrics = out / "metrics.json"
    if rc in (0, 1):  # the run started and ended
        assert metrics.is_file(), stderr
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("epivs-mj: error: "), stderr
    if metrics.is_file():
        m = json.loads(metrics.read_text())
        assert m["stop_reason"] != "error", m["message"]


def mutant_holds(base: str, mutations: list[tuple]) -> int:
    """The property, for one mutant; returns the exit code."""
    with tempfile.TemporaryDirectory(prefix="epivs-fuzz-") as tmp:
        rc, stderr, out = run_mutant(base, mutations, Path(tmp))
        check_outcome(rc, stderr, out)
    return rc


MUTANTS = {"base": st.sampled_from(BASES),
           "mutations": st.tuples(_set_extreme(), st.lists(MUTATION, max_size=2)).map(
               lambda t: [*t[1], t[0]])}


@settings(max_examples=600, deadline=None, derandomize=True, database=None, print_blob=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(**MUTANTS)
def test_no_mutant_of_a_shipped_scenario_breaks_the_cli(base, mutations):
    event(f"exit {mutant_holds(base, mutations)}")  # --hypothesis-show-statistics counts them


def test_the_harness_runs_valid_mutants_and_sees_bad_ones():
    """The property is not vacuous: in-bounds mutants run to a metrics.json, others exit 2."""
    assert mutant_holds("lab/exact_mujoco", [("set", "camera.latency_s", 0.2)]) in (0, 1)
    assert mutant_holds("paper/fig8_noise", [("delete", 0), ("set", "sim.timestep_s", 0.0001)]) in (0, 1)
    assert mutant_holds("rendered/lab_direct", [("set", "camera.noise_px", 1.0)]) in (0, 1)
    assert mutant_holds("paper/fig8_noise", [("set", "camera.latency_s", 1e308)]) == 2
    with tempfile.TemporaryDirectory() as tmp:
        rc, stderr, out = run_mutant("lab/exact_mujoco", [("set", "start.phi_deg", 10.0)], Path(tmp))
        assert rc in (0, 1) and (out / "metrics.json").is_file() and (out / "log.csv").is_file()
        with pytest.raises(AssertionError):  # what a broken run would look like
            check_outcome(1, "Traceback (most recent call last):\n  ...\nOverflowError\n", out)


@pytest.mark.slow
@pytest.mark.parametrize("base", ["lab/exact_mujoco", "paper/fig8_noise"])
@pytest.mark.parametrize("key", NUMERIC)
def test_every_numeric_key_at_every_extreme_and_bound(base, key):
    """Deterministic cover of what the property samples: each numeric key, each extreme value."""
    meta = _meta(key)
    values = list(EXTREMES) + INTS
    for b in (meta[op] for op in ("gt", "ge", "lt", "le") if op in meta):
        values += [b, math.nextafter(b, math.inf), math.nextafter(b, -math.inf)]
    for value in values:
        mutant_holds(base, [("set", key, value)])
