"""What the paper states for each run of the reproduction (``Entry``, ``ENTRIES``) and how a run is
judged against it (``judge``: the final errors, then the further ``CHECKS``).

The runs are the simulations of Section 5.1 (Fig. 5's four starts, Fig. 7's true focal length 4..10
mm against the believed 6 mm, Fig. 8's 0.5 px image noise) in the ideal modes, the settings of the
real experiment of Section 5.2 in the ideal modes, and its analogue on the MuJoCo robot with
rendered images (``scenarios/rendered/lab_direct.toml``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epivs_mj.config import shipped
from epivs_mj.config.scenario import Scenario, check_runnable, load

#: The repository's scenario folder (the entries name files relative to it).
SCENARIOS = shipped.scenarios_dir()

#: True focal lengths of the Fig. 7 runs (mm); the controller believes 6 mm throughout.
FIG7_FOCALS_MM = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)


def num_text(v: object, nd: int) -> str:
    """``v`` with ``nd`` decimals; ``n/a`` when it is not a finite number."""
    return f"{v:.{nd}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"


def cm_text(v: object) -> str:
    """A length in m as cm with 2 decimals; ``n/a`` when it is not a number."""
    return num_text(100.0 * v, 2) if isinstance(v, (int, float)) else "n/a"


# --- what the paper states -----------------------------------------------------------------------


@dataclass(frozen=True)
class Entry:
    """One run of the reproduction and the statement it is judged against."""

    name: str
    group: str                       # fig5, fig7, fig8 or real
    scenario: str                    # file relative to scenarios/
    statement: str                   # the paper, briefly quoted
    ref: str                         # where in the paper
    max_position_m: float            # criterion: final position error below this
    max_heading_deg: float           # criterion: final heading error below this
    checks: tuple[str, ...] = ()     # further criteria, keys of CHECKS
    overrides: tuple[str, ...] = ()  # --set KEY=VALUE applied to the scenario file

    @property
    def stem(self) -> str:
        return Path(self.scenario).stem


@dataclass
class RunData:
    """What the checks see of a finished run."""

    scn: Scenario
    metrics: dict
    log: dict[str, np.ndarray]

    def col(self, name: str) -> np.ndarray:
        a = self.log.get(name)
        if a is None or a.dtype.kind not in "fiu":
            return np.full(len(self.log.get("t", ())), math.nan)
        return a.astype(float)

    @property
    def periods(self) -> np.ndarray:
        """Mask of the control-period rows (the ``final`` row left out)."""
        mode = self.log.get("mode")
        n = len(self.log.get("t", ()))
        return np.ones(n, bool) if mode is None else mode != "final"


def _first(a: np.ndarray) -> float:
    ok = np.flatnonzero(np.isfinite(a))
    return float(a[ok[0]]) if ok.size else math.nan


def _check_opposite_signs(r: RunData) -> tuple[bool, str]:
    e23, e32 = _first(r.col("e23")), _first(r.col("e32"))
    ok = math.isfinite(e23) and math.isfinite(e32) and np.sign(e23) * np.sign(e32) < 0
    return ok, f"e23(0) = {e23:.1f} px, e32(0) = {e32:.1f} px"


def _check_direct(r: RunData) -> tuple[bool, str]:
    x, z, phi = r.col("x"), r.col("z"), r.col("phi")
    ok = np.isfinite(x) & np.isfinite(z) & np.isfinite(phi)
    x, z, phi = x[ok], z[ok], np.degrees(phi[ok])
    if x.size < 2:
        return False, "no path logged"
    d = np.hypot(x, z)
    turn = float(np.max(np.abs(phi)) - abs(phi[0]))
    back = float(np.max(d - np.minimum.accumulate(d)))
    good = turn <= 1.0 and float(np.max(d)) <= d[0] + 1e-9
    return good, (f"|phi| grows at most {max(turn, 0.0):.2f} deg over |phi(0)| = {abs(phi[0]):.1f} deg; "
                  f"distance never above its start; largest back-up {100 * back:.1f} cm")


def _check_bounded_start(r: RunData) -> tuple[bool, str]:
    e23 = _first(r.col("e23"))
    mode = r.log.get("mode")
    first = str(mode[0]) if mode is not None and len(mode) else ""
    ok = math.isfinite(e23) and abs(e23) < 0.5 and first == "bounded"
    return ok, f"e23(0) = {e23:.2g} px, first period '{first}'"


def _check_same_signs_then_flip(r: RunData) -> tuple[bool, str]:
    e23, e32 = r.col("e23"), r.col("e32")
    a, b = _first(e23), _first(e32)
    s1 = (r.col("step") == 1) & np.isfinite(e23)
    flip = bool(np.any(np.sign(e23[s1]) == -np.sign(a))) if math.isfinite(a) else False
    ok = math.isfinite(a) and math.isfinite(b) and np.sign(a) == np.sign(b) and a != 0.0 and flip
    return ok, f"e23(0) = {a:.1f} px, e32(0) = {b:.1f} px, e23 {'changes' if flip else 'keeps'} sign"


def _check_step2_at_T(r: RunData) -> tuple[bool, str]:
    t2 = r.metrics.get("t_step2_s")
    T = r.scn.controller.T_s
    tol = 1.0 / r.scn.camera.rate_hz + 1e-9
    ok = isinstance(t2, (int, float)) and abs(t2 - T) <= tol
    return ok, f"step 2 at {t2:.2f} s" if isinstance(t2, (int, float)) else "step 2 never began"


#: Further criteria: key -> (what it requires, check).
CHECKS: dict[str, tuple[str, Callable[[RunData], tuple[bool, str]]]] = {
    "opposite_signs": ("sign(e23(0)) != sign(e32(0))", _check_opposite_signs),
    "direct": ("direct motion, no initial rotation: |phi| never exceeds |phi(0)| + 1 deg and the "
               "distance to the target never exceeds its start value", _check_direct),
    "bounded_start": ("|e23(0)| < 0.5 px and the first period uses the bounded law (16)",
                      _check_bounded_start),
    "same_signs_then_flip": ("sign(e23(0)) = sign(e32(0)) and e23 changes sign in step 1",
                             _check_same_signs_then_flip),
    "step2_at_T": ("step 2 (e12 feedback) begins at T_s, within one control period", _check_step2_at_T),
}

_FIG5_GOAL = "the goal of driving the robot to a desired pose is attained with good performance"
_FIG7 = ("true f != f_e = 6 mm: \"The robot always reaches the target with good precision and the "
         "tracking error is maintained in a low value\"")


def _fig7_name(f: float) -> str:
    return f"fig7_focal_{f:g}mm"


_FIG5_ROTATE = ("\"the robot starts with sign(e23) = sign(e32) and e23 is controlled to change its sign, "
                "which results in the initial rotation\" (and reaches the target)")

ENTRIES: tuple[Entry, ...] = (
    Entry("fig5_case1_direct", "fig5", "paper/fig5_case1_direct.toml",
          f"\"The case 1 is a direct motion toward the target\"; {_FIG5_GOAL}", "Sec. 5.1.1, Fig. 5",
          0.01, 0.5, ("opposite_signs", "direct")),
    Entry("fig5_case2_singular", "fig5", "paper/fig5_case2_singular.toml",
          "\"the initial pose is singular with e23 = 0 ... the singularity is avoided by the bounded "
          "controller, and then, the robot is driven to the target\"", "Sec. 5.1.1, Fig. 5",
          0.01, 0.5, ("bounded_start",)),
    Entry("fig5_case3_rotate", "fig5", "paper/fig5_case3_rotate.toml",
          _FIG5_ROTATE, "Sec. 5.1.1, Figs. 5-6",
          0.01, 0.5, ("same_signs_then_flip",)),
    Entry("fig5_case4_rotate", "fig5", "paper/fig5_case4_rotate.toml",
          _FIG5_ROTATE, "Sec. 5.1.1, Fig. 5",
          0.01, 0.5, ("same_signs_then_flip",)),
    *(Entry(_fig7_name(f), "fig7", "paper/fig7_focal.toml", _FIG7, "Sec. 5.1.2, Fig. 7", 0.01, 0.5,
            overrides=(f"camera.focal_mm={f!r}",)) for f in FIG7_FOCALS_MM),
    Entry("fig8_noise", "fig8", "paper/fig8_noise.toml",
          "0.5 px image noise, start (-6, -16, -10 deg), 40 s: \"the exponential behavior of the depth "
          "after T = 32 s, which reaches zero by using feedback from e12\"", "Sec. 5.1.2, Fig. 8",
          0.05, 1.0, ("step2_at_T",)),
    Entry("real_experiment", "real", "paper/real_experiment.toml",
          "(settings of the P3-DX run, ideal sensing and plant) \"The final position error is less "
          "than 5 cm and the orientation error is practically negligible\"", "Sec. 5.2, Fig. 9",
          0.05, 1.0),
    Entry("lab_direct", "real", "rendered/lab_direct.toml",
          "(rendered analogue on the MuJoCo P3-DX, lab start (0.8, -2.5, 10 deg)) \"The final position "
          "error is less than 5 cm and the orientation error is practically negligible\"",
          "Sec. 5.2, Fig. 9", 0.05, 1.0),
)


def criterion(e: Entry) -> str:
    """The criterion of ``e`` in words, as the table shows it."""
    parts = ["converged (the law's stop on |e12 - e13|)", f"position < {100 * e.max_position_m:g} cm",
             f"heading < {e.max_heading_deg:g} deg"]
    parts += [CHECKS[c][0] for c in e.checks]
    return "; ".join(parts)


def judge(e: Entry, r: RunData) -> tuple[bool, list[str]]:
    """Whether ``r`` meets ``e``'s statement, and the reasons when it does not (or the check details)."""
    m = r.metrics
    fe = m.get("final_error") or {}
    pos, head = fe.get("position_m"), fe.get("heading_deg")
    fails, notes = [], []
    if not m.get("converged"):
        fails.append(f"stopped with {m.get('stop_reason')}")
    if not isinstance(pos, (int, float)) or not isinstance(head, (int, float)):
        return False, [*fails, "no final pose"]
    if not pos < e.max_position_m:
        fails.append(f"position {cm_text(pos)} cm >= {100 * e.max_position_m:g} cm")
    if not head < e.max_heading_deg:
        fails.append(f"heading {num_text(head, 3)} deg >= {e.max_heading_deg:g} deg")
    for c in e.checks:
        ok, detail = CHECKS[c][1](r)
        (notes if ok else fails).append(detail)
    return not fails, fails or notes


def scenario_of(e: Entry) -> Scenario:
    """The resolved, runnable scenario of ``e`` (``ScenarioError`` when it is not)."""
    path = SCENARIOS / e.scenario
    scn = load(path, list(e.overrides))
    scn = dataclasses.replace(scn, name=e.name)
    check_runnable(scn, path.name)
    return scn
