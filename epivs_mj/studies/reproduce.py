"""``epivs-mj reproduce --out DIR [--only NAME ...] [--workers N] [--quiet]``: the paper's scenarios.

Runs the simulations of Section 5.1 (Fig. 5's four starts, Fig. 7's true focal length 4..10 mm
against the believed 6 mm, Fig. 8's 0.5 px image noise) in the ideal modes, the settings of the
real experiment of Section 5.2 in the ideal modes, and its analogue on the MuJoCo robot with rendered
images (``scenarios/rendered/lab_direct.toml``). Every run is judged against what the paper states
for it, with the criterion written out in the table.

``DIR`` gets one run folder per entry (``DIR/<name>/`` as ``epivs-mj run`` writes it: ``log.csv``,
``metrics.json``, ``scenario.toml``, ``timing.csv``, ``plots/``), combined figures at the top level
(``fig5_paths.png``, ``fig7_focal.png``, ``fig8_noise.png``, ``real_experiment.png``, each when its
runs ran) and ``summary.md``: one table row per run. ``--only`` takes an entry name, a group
(``fig5``, ``fig7``, ``fig8``, ``real``) or a scenario file's stem (``fig7_focal``: all seven focal
lengths), and may be repeated. Exit codes: 0 every run met its statement, 1 some did not, 2 bad
input (a one-line ``ScenarioError``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from epivs_mj.config import shipped
from epivs_mj.config.scenario import Scenario, ScenarioError, check_runnable, load
from epivs_mj.outputs import record

#: The repository's scenario folder (the entries name files relative to it).
SCENARIOS = shipped.scenarios_dir()

#: True focal lengths of the Fig. 7 runs (mm); the controller believes 6 mm throughout.
FIG7_FOCALS_MM = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0)

#: Combined figures at the top level of DIR, by group.
FIGURES = {"fig5": "fig5_paths.png", "fig7": "fig7_focal.png", "fig8": "fig8_noise.png",
           "real": "real_experiment.png"}

#: summary.md table columns, in order.
COLUMNS = ("run", "mode (sensing/plant)", "paper's statement", "criterion", "converged",
           "position error (cm)", "heading error (deg)", "sim time (s)", "statement met")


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
        fails.append(f"position {_cm(pos)} cm >= {100 * e.max_position_m:g} cm")
    if not head < e.max_heading_deg:
        fails.append(f"heading {_num(head, 3)} deg >= {e.max_heading_deg:g} deg")
    for c in e.checks:
        ok, detail = CHECKS[c][1](r)
        (notes if ok else fails).append(detail)
    return not fails, fails or notes


def select(only: list[str] | None) -> list[Entry]:
    """The entries ``--only`` names (entry, group or scenario stem), in table order; all without it."""
    if not only:
        return list(ENTRIES)
    known = {e.name for e in ENTRIES} | {e.group for e in ENTRIES} | {e.stem for e in ENTRIES}
    for name in only:
        if name not in known:
            import difflib

            near = difflib.get_close_matches(name, sorted(known), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ScenarioError(f"--only {name}: unknown run{hint}; known: "
                                f"{', '.join(e.name for e in ENTRIES)}, or a group fig5, fig7, fig8, real")
    want = set(only)
    return [e for e in ENTRIES if {e.name, e.group, e.stem} & want]


def scenario_of(e: Entry) -> Scenario:
    """The resolved, runnable scenario of ``e`` (``ScenarioError`` when it is not)."""
    path = SCENARIOS / e.scenario
    scn = load(path, list(e.overrides))
    scn = dataclasses.replace(scn, name=e.name)
    check_runnable(scn, path.name)
    return scn


# --- running -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One run for a worker (picklable)."""

    name: str
    scenario: Scenario
    out_dir: str
    env: dict[str, str] = field(default_factory=dict)


def run_job(job: Job) -> dict:
    """Run one entry in this process and write its plots; returns metrics.json's dict. Never raises."""
    for k, v in job.env.items():
        os.environ.setdefault(k, v)
    t0 = time.perf_counter()
    try:
        from epivs_mj.run.loop import run

        metrics = run(job.scenario, Path(job.out_dir))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row of the table
        return {"name": job.name, "converged": False, "stop_reason": "error",
                "message": f"{type(exc).__name__}: {exc}", "final_error": {},
                "sim_time_s": None, "wall_time_s": time.perf_counter() - t0, "steps": 0}
    if metrics.get("steps", 0) > 0:
        try:
            from epivs_mj.outputs.plots import make_plots

            make_plots(Path(job.out_dir), ("png",))
        except Exception as exc:  # noqa: BLE001 - the run stands without its plots
            metrics["plot_error"] = f"{type(exc).__name__}: {exc}"
    return metrics


def execute(jobs: list[Job], workers: int, on_done: Callable[[str, dict], None] | None = None
            ) -> dict[str, dict]:
    """Run ``jobs`` (in this process, or ``workers`` spawned processes); metrics by run name."""
    results: dict[str, dict] = {}

    def done(name: str, m: dict) -> None:
        results[name] = m
        if on_done is not None:
            on_done(name, m)

    # the rendered runs are the long ones: start them first so that the pool ends together
    order = sorted(jobs, key=lambda j: j.scenario.sensing != "rendered")
    if workers <= 1 or len(order) <= 1:
        for j in order:
            done(j.name, run_job(j))
        return results
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=min(workers, len(order)),
                               mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = {pool.submit(run_job, j): j for j in order}
        for fut in as_completed(futures):
            j = futures[fut]
            try:
                m = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. a worker process that died
                m = {"name": j.name, "converged": False, "stop_reason": "error",
                     "message": f"worker failed: {type(exc).__name__}: {exc}", "final_error": {},
                     "steps": 0}
            done(j.name, m)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return results


# --- results -------------------------------------------------------------------------------------


@dataclass
class Outcome:
    """An entry, its run and the verdict."""

    entry: Entry
    scn: Scenario
    run_dir: Path
    metrics: dict
    met: bool
    notes: list[str]
    log: dict[str, np.ndarray]

    @property
    def data(self) -> RunData:
        return RunData(self.scn, self.metrics, self.log)


def _read_log(run_dir: Path) -> dict[str, np.ndarray]:
    from epivs_mj.outputs.plots import read_log

    p = run_dir / "log.csv"
    return read_log(p) if p.is_file() else {}


def outcome(e: Entry, scn: Scenario, run_dir: Path, metrics: dict) -> Outcome:
    """Judge a finished run from its folder's log.csv and its metrics."""
    log = _read_log(run_dir)
    met, notes = judge(e, RunData(scn, metrics, log))
    if metrics.get("stop_reason") == "error" and metrics.get("message"):
        notes = [*notes, str(metrics["message"])]
    return Outcome(e, scn, run_dir, metrics, met, notes, log)


def _num(v: object, nd: int) -> str:
    return f"{v:.{nd}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"


def _cm(v: object) -> str:
    return _num(100.0 * v, 2) if isinstance(v, (int, float)) else "n/a"


def _float(v: object) -> float:
    return float(v) if isinstance(v, (int, float)) else math.nan


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def tracking_mse(log: dict[str, np.ndarray]) -> tuple[float, float]:
    """Mean squared tracking error of e23 and e32 against their references over step 1 (px^2)."""
    def col(n: str) -> np.ndarray:
        a = log.get(n)
        return a.astype(float) if a is not None and a.dtype.kind in "fiu" else np.array([])

    step = col("step")
    out = []
    for name in ("e23", "e32"):
        y, ref = col(name), col(name + "_ref")
        if step.size == 0 or y.size != step.size or ref.size != step.size:
            out.append(math.nan)
            continue
        d = (y - ref)[(step == 1) & np.isfinite(y) & np.isfinite(ref)]
        out.append(float(np.mean(d ** 2)) if d.size else math.nan)
    return out[0], out[1]


def summary_markdown(outcomes: list[Outcome], figures: list[Path], wall_s: float, workers: int) -> str:
    """The text of summary.md."""
    n_met = sum(o.met for o in outcomes)
    lines = [
        "# Reproduction of Becerra, López-Nicolás and Sagüés (IEEE T-RO 2011), Section 5",
        "",
        f"{n_met} of {len(outcomes)} runs meet the paper's statement; wall time {wall_s:.1f} s "
        f"({workers} worker{'s' if workers != 1 else ''}).",
        "",
        "The paper gives no numbers for its simulations beyond the figures, so each statement is "
        "turned into the explicit criterion of its row; the real experiment's \"less than 5 cm\" is "
        "taken as written, \"practically negligible\" orientation error as below 1 deg. References are "
        "to the paper's sections and figures (the text in shared/paper has no page numbers). Errors "
        "are the final pose's distance to the target and |heading| at the end of the run.",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "|".join("---" for _ in COLUMNS) + "|",
    ]
    for o in outcomes:
        e, m = o.entry, o.metrics
        fe = m.get("final_error") or {}
        verdict = "yes" if o.met else "**no**"
        if o.notes:
            verdict += f" ({'; '.join(o.notes)})"
        row = (f"[{e.name}]({e.name}/)", f"{o.scn.sensing}/{o.scn.plant}", f"{e.statement} ({e.ref})",
               criterion(e), "yes" if m.get("converged") else f"no ({m.get('stop_reason')})",
               _cm(fe.get("position_m")), _num(fe.get("heading_deg"), 3), _num(m.get("sim_time_s"), 2),
               verdict)
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    fig7 = [o for o in outcomes if o.entry.group == "fig7"]
    if fig7:
        lines += ["", "Fig. 7 (believed f_e = 6 mm): mean squared tracking error over step 1, as the paper "
                  "plots it.", "", "| true f (mm) | MSE e23 (px^2) | MSE e32 (px^2) |", "|---|---|---|"]
        for o in sorted(fig7, key=lambda o: o.scn.camera.focal_mm):
            a, b = tracking_mse(o.log)
            lines.append(f"| {o.scn.camera.focal_mm:g} | {_num(a, 3)} | {_num(b, 3)} |")
    lines += ["", "Runs: scenario file and overrides.", ""]
    for o in outcomes:
        sets = "".join(f" --set {s}" for s in o.entry.overrides)
        lines.append(f"- `{o.entry.name}`: `scenarios/{o.entry.scenario}`{sets}")
    if figures:
        lines += ["", "Figures: " + ", ".join(f"[{p.name}]({p.name})" for p in figures) +
                  "; each run's own figures are in `<run>/plots/`."]
    return "\n".join(lines) + "\n"


# --- combined figures ----------------------------------------------------------------------------


def _save(fig, path: Path) -> Path:
    fig.savefig(path, format="png", dpi=110)
    return path


def plot_fig5_paths(outcomes: list[Outcome], path: Path) -> Path:
    """The Fig. 5 paths on one x-z plot, with the robot at the start and the target."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    from epivs_mj.outputs.plots import glyph

    fig = Figure(figsize=(7.0, 7.5), layout="constrained")
    ax = fig.subplots()
    size = 0.35
    for k, o in enumerate(outcomes):
        d = o.data
        x, z, phi = d.col("x"), d.col("z"), d.col("phi")
        ok = np.isfinite(x) & np.isfinite(z) & np.isfinite(phi)
        if not ok.any():
            continue
        x, z, phi = x[ok], z[ok], phi[ok]
        c = f"C{k}"
        fe = o.metrics.get("final_error") or {}
        lab = f"{o.entry.name} ({_cm(fe.get('position_m'))} cm, {_num(fe.get('heading_deg'), 2)} deg)"
        ax.plot(x, z, "-", color=c, lw=1.6, label=lab)
        every = max(1, len(x) // 10)
        for i in range(0, len(x), every):
            ax.add_patch(Polygon(glyph(x[i], z[i], phi[i], size), closed=True, fc=c, ec="k", lw=0.4,
                                 alpha=0.45))
        ax.add_patch(Polygon(glyph(x[0], z[0], phi[0], 1.5 * size), closed=True, fc=c, ec="k", lw=0.8))
    ax.add_patch(Polygon(glyph(0.0, 0.0, 0.0, 1.5 * size), closed=True, fc="none", ec="r", lw=1.8,
                         label="target (0, 0, 0 deg)", zorder=5))
    ax.plot([0.0], [0.0], "+", color="r", ms=12, zorder=5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title("Fig. 5: paths from four initial locations (exact epipoles, unicycle)", fontsize=10)
    return _save(fig, path)


def plot_fig7_focal(outcomes: list[Outcome], path: Path) -> Path:
    """Final error and step-1 tracking error against the true focal length (believed 6 mm)."""
    from matplotlib.figure import Figure

    rows = sorted(outcomes, key=lambda o: o.scn.camera.focal_mm)
    f = np.array([o.scn.camera.focal_mm for o in rows])
    fe = [o.metrics.get("final_error") or {} for o in rows]
    pos = 100.0 * np.array([_float(d.get("position_m")) for d in fe])
    head = np.array([_float(d.get("heading_deg")) for d in fe])
    mse = np.array([tracking_mse(o.log) for o in rows]).reshape(-1, 2)
    conv = np.array([bool(o.metrics.get("converged")) for o in rows])
    believed = rows[0].scn.controller.focal_mm if rows else 6.0
    fig = Figure(figsize=(7.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    lim_pos = 100.0 * rows[0].entry.max_position_m if rows else 1.0
    lim_head = rows[0].entry.max_heading_deg if rows else 0.5
    for ax, y, lab, lim in ((axes[0], pos, "final position error (cm)", lim_pos),
                            (axes[1], head, "final heading error (deg)", lim_head)):
        ax.plot(f, y, "-", color="C0", lw=1.0)
        ax.plot(f[conv], y[conv], "o", color="C0", label="converged")
        if (~conv).any():
            ax.plot(f[~conv], y[~conv], "X", color="C3", ms=9, label="not converged")
        ax.axhline(lim, color="C3", ls="--", lw=0.9, label=f"criterion ({lim:g})")
        ax.set_ylabel(lab)
        ax.set_ylim(bottom=0.0)
    for j, (name, c) in enumerate((("e23", "C0"), ("e32", "C1"))):
        axes[2].plot(f, mse[:, j], "o-", color=c, label=f"{name} - {name}_ref")
    axes[2].set_ylabel("step-1 MSE tracking error (px$^2$)")
    axes[2].set_xlabel("true focal length f (mm)")
    for ax in axes:
        ax.axvline(believed, color="0.4", ls=":", lw=1.0, label=f"believed f_e = {believed:g} mm")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 7: robustness to the focal length (projected points, 8-point F, "
                 "start (2, -7, 30 deg))", fontsize=10)
    return _save(fig, path)


def plot_fig8_noise(o: Outcome, path: Path) -> Path:
    """Fig. 8's panels for the noise run: path (a), state (c), e23/e32 (d), step 2 (e), velocities (f)."""
    from matplotlib.figure import Figure

    from epivs_mj.outputs import plots

    r = plots.RunLog(o.run_dir)
    fig = Figure(figsize=(17.0, 10.5), layout="constrained")
    top, bottom = fig.subfigures(2, 1)
    sa, sc, sd = top.subfigures(1, 3)
    se, sf, sn = bottom.subfigures(1, 3)
    panels = (
        (sa, 1, "(a) robot trajectory", lambda a: plots.plot_path(r, a[0])),
        (sc, 3, "(c) state", lambda a: plots.plot_state(r, a)),
        (sd, 2, "(d) epipoles e23, e32", lambda a: plots.plot_epipoles_step1(r, a)),
        (se, 3, "(e) step-2 epipoles", lambda a: plots.plot_epipoles_step2(r, a)),
        (sf, 2, "(f) velocities", lambda a: plots.plot_velocities(r, a)),
    )
    for sub, n, title, draw in panels:
        axes = list(np.atleast_1d(sub.subplots(n, 1, sharex=n > 1)))
        draw(axes)
        sub.suptitle(title, fontsize=10)
    ax = sn.subplots()
    ax.set_axis_off()
    m = o.metrics
    fe = m.get("final_error") or {}
    text = "\n".join([
        f"{o.entry.name}: {m.get('stop_reason')}",
        f"noise {o.scn.camera.noise_px:g} px, {o.scn.camera.rate_hz:g} Hz, T = {o.scn.controller.T_s:g} s",
        f"final position error {_cm(fe.get('position_m'))} cm",
        f"final heading error {_num(fe.get('heading_deg'), 3)} deg",
        f"sim time {_num(m.get('sim_time_s'), 2)} s",
        f"statement met: {'yes' if o.met else 'no'}",
        "(b), the image points, is not logged",
    ])
    ax.text(0.05, 0.6, text, transform=ax.transAxes, va="center", fontsize=11, family="monospace")
    fig.suptitle("Fig. 8: image noise 0.5 px, start (-6, -16, -10 deg)", fontsize=11)
    return _save(fig, path)


def plot_real(outcomes: list[Outcome], path: Path) -> Path:
    """The real experiment's settings (ideal) and the rendered MuJoCo analogue: paths and distance."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12.0, 5.0), layout="constrained")
    a0, a1 = fig.subplots(1, 2)
    for k, o in enumerate(outcomes):
        d = o.data
        x, z, t = d.col("x"), d.col("z"), d.col("t")
        c = f"C{k}"
        lab = f"{o.entry.name} ({o.scn.sensing}/{o.scn.plant})"
        a0.plot(x, z, "-", color=c, lw=1.5, label=lab)
        a0.plot(x[:1], z[:1], "o", color=c)
        a1.plot(t, 100.0 * np.hypot(x, z), "-", color=c, label=lab)
        t2 = o.metrics.get("t_step2_s")
        if isinstance(t2, (int, float)):
            a1.axvline(t2, color=c, ls=":", lw=0.9, label=f"step 2 ({t2:.1f} s)")
    a0.plot([0.0], [0.0], "r+", ms=12, label="target")
    a0.set_aspect("equal", adjustable="datalim")
    a0.set_xlabel("x (m)")
    a0.set_ylabel("z (m)")
    a1.axhline(5.0, color="C3", ls="--", lw=0.9, label="paper: < 5 cm")
    a1.set_yscale("log")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("distance to the target (cm)")
    for ax in (a0, a1):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Sec. 5.2, Fig. 9: the real experiment's settings (ideal) and the rendered MuJoCo analogue",
                 fontsize=10)
    return _save(fig, path)


def combined_figures(outcomes: list[Outcome], out: Path) -> list[Path]:
    """The top-level figures of the groups that ran (a figure that fails is left out, with a warning)."""
    by: dict[str, list[Outcome]] = {}
    for o in outcomes:
        if o.log:
            by.setdefault(o.entry.group, []).append(o)
    makers: dict[str, Callable[[list[Outcome], Path], Path]] = {
        "fig5": plot_fig5_paths, "fig7": plot_fig7_focal,
        "fig8": lambda os_, p: plot_fig8_noise(os_[0], p), "real": plot_real,
    }
    written = []
    for group, name in FIGURES.items():
        if group not in by:
            continue
        try:
            written.append(makers[group](by[group], out / name))
        except Exception as exc:  # noqa: BLE001 - the table matters more than one figure
            print(f"epivs-mj: warning: {name} not written: {type(exc).__name__}: {exc}", file=sys.stderr)
    return written


# --- command line --------------------------------------------------------------------------------


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``epivs-mj reproduce``: 0 every run met its statement, 1 otherwise; bad input raises ScenarioError."""
    workers = getattr(args, "workers", None)
    workers = 1 if workers is None else workers
    if workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {workers}")
    entries = select(getattr(args, "only", None))
    scns = {e.name: scenario_of(e) for e in entries}
    out = record.prepare_out(args.out)
    quiet = bool(getattr(args, "quiet", False))
    env = {"LP_NUM_THREADS": "1"} if workers > 1 else {}
    for k, v in env.items():
        os.environ.setdefault(k, v)  # spawned workers inherit it before Mesa starts
    jobs = [Job(e.name, scns[e.name], str((out / e.name).resolve()), env) for e in entries]

    from tqdm import tqdm

    bar = tqdm(total=len(jobs), unit="run", disable=True if quiet else None, file=sys.stderr, leave=False)

    def on_done(name: str, m: dict) -> None:
        bar.set_postfix_str(name, refresh=False)
        bar.update(1)

    t0 = time.perf_counter()
    try:
        results = execute(jobs, workers, on_done)
    finally:
        bar.close()
    outcomes = [outcome(e, scns[e.name], out / e.name, results[e.name]) for e in entries]
    figures = combined_figures(outcomes, out)
    wall = time.perf_counter() - t0
    record.write_atomic(out / "summary.md", summary_markdown(outcomes, figures, wall, workers))
    if not quiet:
        for o in outcomes:
            fe = o.metrics.get("final_error") or {}
            print(f"{o.entry.name}: {'met' if o.met else 'NOT met'} ({o.metrics.get('stop_reason')}, "
                  f"{_cm(fe.get('position_m'))} cm, {_num(fe.get('heading_deg'), 3)} deg)")
        n_met = sum(o.met for o in outcomes)
        print(f"reproduce: {n_met} of {len(outcomes)} statements met, wall {wall:.1f} s -> "
              f"{out / 'summary.md'}")
    return 0 if all(o.met for o in outcomes) else 1


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``reproduce`` on the CLI's subparsers."""
    p = subparsers.add_parser(
        "reproduce", help="run the paper's scenarios (Figs. 5, 7, 8, real experiment) and check them",
        description="Run the paper's Section 5 scenarios, write their figures and DIR/summary.md (final "
        "errors against the paper's statements). Exit 0 when every run meets its statement, 1 otherwise.")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (one run folder per entry)")
    p.add_argument("--only", action="append", default=None, metavar="NAME",
                   help="run only this entry, group (fig5, fig7, fig8, real) or scenario stem "
                   "(repeatable)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="worker processes (default 1: in this process)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary lines")
    p.set_defaults(func=cmd_reproduce)
    return p
