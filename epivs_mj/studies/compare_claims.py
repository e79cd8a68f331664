"""The paper's claims (a)-(d) over the runs of a law comparison, each with the figures measured
here and a verdict by its rule (``studies.compare`` states the rules)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from epivs_mj.studies.compare_runs import (
    CALIBRATION_KEYS,
    CLAIM_POSITION_M,
    CLAIM_SUCCESS,
    MARIOTTINI,
    NOISE_KEY,
    NOT_MEASURED,
    PAPER,
    PBVS,
    SINGULAR_DEG,
    TWO_VIEW,
    Run,
    figure_values,
    groups,
    median,
    num,
    peak,
    success,
)


def fmt(v: float, spec: str) -> str:
    """``spec.format(v)``; ``n/a`` for NaN."""
    return "n/a" if isinstance(v, float) and not math.isfinite(v) else spec.format(v)


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims with the figures measured and a verdict."""

    key: str
    title: str
    rule: str
    verdict: str
    figures: str


def _cm(v: float) -> str:
    return fmt(100 * v, "{:.2f} cm")


def claim_a(runs: Sequence[Run]) -> Claim:
    """(a) depth correction: becerra2011's median position error vs becerra2008's depth error."""
    title = "(a) depth correction, unlike the two-view SMC of ref. [20]"
    rule = (f"met when {PAPER}'s median final position error is below {TWO_VIEW}'s median final "
            "depth error |z| (all runs of each law)")
    law = groups(runs)
    a, b = law.get(PAPER, []), law.get(TWO_VIEW, [])
    if not figure_values(a, "position_m").size or not figure_values(b, "depth_m").size:
        missing = [n for n, rs in ((PAPER, a), (TWO_VIEW, b)) if not rs]
        why = f" (no {' or '.join(missing)} runs)" if missing else " (no final errors)"
        return Claim("a", title, rule, NOT_MEASURED, f"nothing to compare{why}")
    pa, za, pb, zb = (median(a, "position_m"), median(a, "depth_m"), median(b, "position_m"),
                      median(b, "depth_m"))
    fig = (f"{PAPER}: median position error {_cm(pa)}, depth |z| {_cm(za)}, success "
           f"{_pct(success(a))} ({len(a)} runs); {TWO_VIEW}: median position error {_cm(pb)}, "
           f"depth |z| {_cm(zb)}, success {_pct(success(b))} ({len(b)} runs)")
    return Claim("a", title, rule, "met" if pa < zb else "not met", fig)


def _pct(v: float) -> str:
    return fmt(100 * v, "{:.0f}%")


def claim_b(runs: Sequence[Run]) -> Claim:
    """(b) direct path, bounded v through the singularity: becerra2011 vs mariottini2007."""
    title = ("(b) a direct path with bounded velocities through the singularity, where [7] steers "
             "away and backs in")
    rule = (f"on the starts whose heading is within {SINGULAR_DEG:g} deg of the bearing to the target: "
            f"met when {PAPER} converges in at least {CLAIM_SUCCESS:.0%} of them, its median path "
            f"ratio is below {MARIOTTINI}'s, its median reverse distance is not above {MARIOTTINI}'s, "
            "and its largest |v| before saturation is within controller.v_max")
    sing = [r for r in runs if abs(r.off_bearing_deg()) <= SINGULAR_DEG]  # False for NaN starts
    law = groups(sing)
    a, b = law.get(PAPER, []), law.get(MARIOTTINI, [])
    if not a or not b:
        missing = [n for n, rs in ((PAPER, a), (MARIOTTINI, b)) if not rs]
        why = ("no start at or near the singularity" if not sing
               else f"no {' or '.join(missing)} runs from the singular starts")
        return Claim("b", title, rule, NOT_MEASURED, why)
    ra, rb = median(a, "path_ratio"), median(b, "path_ratio")
    ba, bb = median(a, "reverse_m"), median(b, "reverse_m")
    va, vb, vraw, vmax = (peak(a, "max_abs_v"), peak(b, "max_abs_v"), peak(a, "max_abs_v_unsaturated"),
                          peak(a, "v_max"))
    starts = len({r.start for r in sing})
    fig = (f"{starts} start(s), {len(a)} {PAPER} and {len(b)} {MARIOTTINI} runs; {PAPER}: success "
           f"{_pct(success(a))}, path ratio {fmt(ra, '{:.3f}')}, reverse {fmt(ba, '{:.3f}')} m, max |v| "
           f"{fmt(va, '{:.3f}')} m/s ({fmt(vraw, '{:.3f}')} before saturation, v_max "
           f"{fmt(vmax, '{:.2f}')}); {MARIOTTINI}: success {_pct(success(b))}, path ratio "
           f"{fmt(rb, '{:.3f}')}, reverse {fmt(bb, '{:.3f}')} m, max |v| {fmt(vb, '{:.3f}')} m/s")
    ok = (success(a) >= CLAIM_SUCCESS and ra < rb and ba <= bb and math.isfinite(vraw)
          and (not math.isfinite(vmax) or vraw <= vmax))
    return Claim("b", title, rule, "met" if ok else "not met", fig)


def _per_condition(runs: Sequence[Run], keys: Sequence[str], laws: Sequence[str]) -> tuple[list, str]:
    """Runs of each law by the values of ``keys``; the figures as text, one condition a line."""
    conds: dict[tuple[str, ...], dict[str, list[Run]]] = {}
    for r in runs:
        if r.group in laws:
            c = dict(r.condition)
            conds.setdefault(tuple(c[k] for k in keys), {}).setdefault(r.group, []).append(r)
    lines = []
    for values, law in conds.items():
        label = ", ".join(f"{k} = {v}" for k, v in zip(keys, values, strict=True))
        parts = [f"{n}: success {_pct(success(law[n]))}, median position error "
                 f"{_cm(median(law[n], 'position_m'))}" for n in laws if n in law]
        lines.append(f"  - {label}: " + "; ".join(parts))
    return list(conds.values()), "per condition\n" + "\n".join(lines)


def _robust_claim(key: str, title: str, runs: Sequence[Run], keys: Sequence[str], what: str,
                  others: Sequence[str]) -> Claim:
    """(c) and (d): becerra2011's success and median error in every condition of ``keys``."""
    rule = (f"met when {PAPER} converges in at least {CLAIM_SUCCESS:.0%} of the runs of every {what} "
            f"condition with a median final position error within {CLAIM_POSITION_M * 100:g} cm")
    if not keys:
        return Claim(key, title, rule, NOT_MEASURED, f"the grid varies no {what} key")
    conds, text = _per_condition(runs, keys, [PAPER, *others])
    paper = [c[PAPER] for c in conds if PAPER in c]
    if len(paper) < 2:
        return Claim(key, title, rule, NOT_MEASURED, f"fewer than two {what} conditions with {PAPER} runs")
    ok = all(success(rs) >= CLAIM_SUCCESS and median(rs, "position_m") <= CLAIM_POSITION_M for rs in paper)
    return Claim(key, title, rule, "met" if ok else "not met", text)


def claim_c(runs: Sequence[Run]) -> Claim:
    """(c) no calibration: becerra2011 over the focal-length (principal point) conditions, pbvs beside."""
    varying = dict(runs[0].condition) if runs else {}
    keys = [k for k in CALIBRATION_KEYS if k in varying]
    return _robust_claim("c", "(c) no calibration: robust to the focal length and the principal point",
                         runs, keys, "calibration", [PBVS])


def claim_d(runs: Sequence[Run]) -> Claim:
    """(d) robustness to image noise: becerra2011 over the camera.noise_px levels."""
    levels = {num(dict(r.condition).get(NOISE_KEY)) for r in runs}
    keys = [NOISE_KEY] if len(levels) > 1 and any(v > 0 for v in levels) else []
    others = [g for g in groups(runs) if g != PAPER]
    return _robust_claim("d", "(d) robust to image noise", runs, keys, "image-noise", others)


def claims(runs: Sequence[Run]) -> list[Claim]:
    """Claims (a)-(d) of issue 12 with their verdicts."""
    return [claim_a(runs), claim_b(runs), claim_c(runs), claim_d(runs)]

