"""``DIR/features.md``: a sweep over what the rendered images are matched by (``vision.features``)
and the scene they show (``scene``), condition by condition.

The sweep's hook (``maybe_report``) writes it when the sweep varies ``vision.features`` or
``scene`` (``FEATURE_KEYS``) in its ``[grid]`` or ``[[conditions]]``. Its table is
``condition_report``'s (runs, converged, goal reached, p95 final errors, median epipole error
against eqs. (3)-(5), fewest I2-I3 matches, median inlier ratio, vision cost per frame, other
stops). Below it, each generic detector (orb, sift, akaze where runs used it) is judged by a
written rule (``EPIPOLE_RULE``): the median epipole error of its runs at baselines of at least
1 m is at most ``MAX_EPIPOLE_PX`` (1.5 px, the figure the study is held to). Then what
``vision.features = "auto"`` picks in a scene without codes (``config.auto.features``), and whether
this sweep's figures agree with it. Each run's detector and scene are read from its folder's
scenario.toml ("auto" resolved: ``scenario.features_of``), not from the condition's name.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from epivs_mj.config import auto
from epivs_mj.config.scenario import ScenarioError, features_of, load
from epivs_mj.config.tables import CODED_SCENES, GENERIC_FEATURES
from epivs_mj.studies import condition_report
from epivs_mj.studies.epipole_errors import MIN_BASELINE_M
from epivs_mj.studies.sweep_file import Sweep

__all__ = ["EPIPOLE_RULE", "FEATURE_KEYS", "MAX_EPIPOLE_PX", "Verdict", "auto_pick", "markdown",
           "maybe_report", "run_setup", "varies", "verdicts"]

#: The keys whose variation makes a sweep a features study.
FEATURE_KEYS = ("vision.features", "scene")
#: The study's figure: the most median epipole error (px) a generic detector may leave at >= 1 m.
MAX_EPIPOLE_PX = 1.5
EPIPOLE_RULE = (f"a generic detector meets the study's figure when the median, over the runs "
                f"that used it, of each run's median epipole error (|e23|, |e32| against eqs. (3)-(5) "
                f"at the true poses, over the periods at least {MIN_BASELINE_M:g} m from the "
                f"target) is at most {MAX_EPIPOLE_PX:g} px")


def varies(sw: Sweep) -> bool:
    """Whether ``sw`` varies ``vision.features`` or ``scene`` (its grid or its conditions)."""
    keys = set(sw.grid) | {k for c in sw.conditions for k in c.sets}
    return bool(keys & set(FEATURE_KEYS))


def run_setup(run_dir: Path) -> tuple[str, str] | None:
    """(detector, scene) of the run in ``run_dir`` (its scenario.toml; "auto" resolved, a room by
    its file name); None if unreadable."""
    try:
        scn = load(Path(run_dir) / "scenario.toml")
    except (OSError, ScenarioError):
        return None
    return features_of(scn), Path(scn.scene).name if scn.scene.endswith(".xml") else scn.scene


@dataclass(frozen=True)
class Verdict:
    """One detector's epipole figure: the median over its runs (NaN when no run had a period at
    least 1 m from the target), per scene too, and the rule's verdict (None: not judged)."""

    detector: str
    runs: int
    error_px: float
    by_scene: dict[str, float] = field(default_factory=dict)

    @property
    def met(self) -> bool | None:
        if self.detector not in GENERIC_FEATURES or not math.isfinite(self.error_px):
            return None
        return self.error_px <= MAX_EPIPOLE_PX

    def line(self) -> str:
        scenes = ", ".join(f"{s} {condition_report.fmt(e)} px" for s, e in self.by_scene.items())
        figure = (f"{self.detector}: {condition_report.fmt(self.error_px)} px median over "
                  f"{self.runs} run{'s' if self.runs != 1 else ''}" + (f" ({scenes})" if scenes else ""))
        if self.detector not in GENERIC_FEATURES:
            return f"- {figure}: the coded corners, for reference (not judged)"
        if self.met is None:
            return f"- {figure}: not judged (no period at least {MIN_BASELINE_M:g} m from the target)"
        return f"- {figure}: **{'met' if self.met else 'not met'}**"


def verdicts(rows: Sequence[dict], out: Path) -> list[Verdict]:
    """Each detector's ``Verdict`` (the generic ones in ``GENERIC_FEATURES`` order, coded last),
    of the runs whose folder is readable."""
    out = Path(out)
    by: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        setup = run_setup(out / r["run_dir"]) if r.get("run_dir") else None
        if setup is None:
            continue
        det, scene = setup
        by.setdefault(det, {}).setdefault(scene, []).append(condition_report.run_epipole_px(r, out))
    order = [d for d in (*GENERIC_FEATURES, "coded") if d in by]
    res = []
    for det in order:
        errs = [e for es in by[det].values() for e in es]
        res.append(Verdict(det, len(errs), condition_report.median(errs),
                           {s: condition_report.median(es) for s, es in by[det].items()}))
    return res


def auto_pick() -> str:
    """What ``vision.features = "auto"`` becomes in a scene without coded boards."""
    return auto.features("auto", coded=False)


def _auto_lines(found: list[Verdict]) -> list[str]:
    pick = auto_pick()
    lines = [f"`vision.features = \"auto\"` (epivs_mj/config/auto.py, `features`) picks "
             f"**{pick}** in a scene without coded boards (the gallery, a user's room) and the "
             f"coded corners where the scene has them ({', '.join(CODED_SCENES)}). Why {pick}, as "
             "`auto.features` gives it: of the generic detectors, the one whose epipoles measured "
             "best (docs/results/features.md)."]
    judged = [v for v in found if v.met is not None]
    if judged:
        best = min(judged, key=lambda v: v.error_px)
        agree = ("agrees with that pick" if best.detector == pick
                 else f"does not agree: {pick} is not the best measured here")
        lines += ["", f"In this sweep the generic detector with the smallest median epipole error "
                      f"is {best.detector} ({condition_report.fmt(best.error_px)} px): it {agree}."]
    return lines


def markdown(sw: Sweep, rows: Sequence[dict], out: Path) -> str:
    """The report's text."""
    from epivs_mj.vision.keypoints import available

    out = Path(out)
    lines = [f"# {sw.name}: what the images are matched by", ""]
    if sw.description:
        lines += [sw.description, ""]
    table, _ = condition_report.table(rows, out, list(sw.grid))
    lines += [condition_report.intro(sw.path, len(rows)), "", *table]
    found = verdicts(rows, out)
    lines += ["", "## Epipoles of the generic detectors", "", f"Rule: {EPIPOLE_RULE}.", ""]
    lines += [v.line() for v in found] or ["Not judged: no run folder could be read."]
    ran = {v.detector for v in found}
    lines += [f"- {d}: not run" + ("" if available(d) else " (not in this OpenCV build)")
              for d in GENERIC_FEATURES if d not in ran]
    lines += ["", "## What \"auto\" picks without codes", "", *_auto_lines(found)]
    return "\n".join(lines) + "\n"


def maybe_report(sw: Sweep, rows: Sequence[dict], out: Path) -> list[Path]:
    """The sweep's hook: ``DIR/features.md`` when ``sw`` varies ``vision.features`` or ``scene``."""
    if not varies(sw):
        return []
    return condition_report.write(out, "features.md", markdown(sw, rows, Path(out)))
