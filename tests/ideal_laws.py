"""Every law in the ideal mode (exact sensing, kinematic plant, 50 Hz) from the four Fig. 5 starts
and 20 random paper-region starts: final errors per law (issue 12's "done when").

    MUJOCO_GL=egl .venv/bin/python tests/ideal_laws.py [--duration 120] [--out DIR]

Random starts: |x| in [0.5, 6] m, z in [-16, -4] m, heading within 30 deg of the bearing to the
target (``sweep.RandomStarts``, seed 12). Each run gets ``duration_s`` (120 s: mariottini2007
backs away and comes back, it needs ~50 s); each law stops on its own condition.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from epivs_mj.config.scenario import LAWS, load  # noqa: E402
from epivs_mj.run.loop import run  # noqa: E402
from epivs_mj.studies.sweep import RandomStarts  # noqa: E402

FIG5 = sorted((ROOT / "scenarios" / "paper").glob("fig5_*.toml"))
RANDOM = RandomStarts(n=20, seed=12, x=(-6.0, 6.0), z=(-16.0, -4.0), heading_off_deg=(-30.0, 30.0),
                      min_abs_x=0.5)


def starts() -> list[tuple[str, list[str]]]:
    """(label, overrides on fig5_case1_direct) for the 24 starts."""
    out = []
    for f in FIG5:
        s = load(f).start
        out.append((f.stem, [f"start.x={s.x}", f"start.z={s.z}", f"start.phi_deg={s.phi_deg}"]))
    for i, (x, z, phi) in enumerate(RANDOM.draw()):
        out.append((f"random{i:02d}", [f"start.x={x}", f"start.z={z}", f"start.phi_deg={phi}"]))
    return out


def measure(law: str, duration: float, out: Path, extra: list[str] = ()) -> list[dict]:
    """One row per start: label, stop_reason, |x|, z, heading (deg), position error, path figures."""
    rows = []
    for label, sets in starts():
        scn = load(FIG5[0], sets + [f"controller.law='{law}'", f"duration_s={duration}", *extra])
        m = run(scn, out / law / label)
        p = m["final_pose"]
        rows.append({"start": label, "x0": scn.start.x, "z0": scn.start.z,
                     "stop": m["stop_reason"], "abs_x_m": abs(p["x_m"]),
                     "z_m": p["z_m"], "pos_m": m["final_error"]["position_m"],
                     "head_deg": m["final_error"]["heading_deg"], "path_ratio": m["path_ratio"],
                     "reverse_m": m["reverse_m"], "max_v": m["max_abs_v"],
                     "t_s": m["sim_time_s"]})
    return rows


def summary(law: str, rows: list[dict]) -> str:
    pos = [r["pos_m"] for r in rows]
    head = [r["head_deg"] for r in rows]
    if law == "becerra2008":  # aligned: |x| <= 1 cm, heading <= 0.5 deg; depth left reported
        ok = [r["abs_x_m"] <= 0.01 and r["head_deg"] <= 0.5 for r in rows]
        depth = [abs(r["z_m"]) for r in rows]
        extra = (f"; |x| median {statistics.median(r['abs_x_m'] for r in rows) * 100:.2f} cm, "
                 f"max {max(r['abs_x_m'] for r in rows) * 100:.2f} cm; depth error |z| median "
                 f"{statistics.median(depth):.3f} m, max {max(depth):.3f} m")
    else:
        ok = [r["pos_m"] <= 0.01 and r["head_deg"] <= 0.5 for r in rows]
        extra = "; outside: " + ", ".join(f"{r['start']} ({r['x0']:g}, {r['z0']:g}): {r['stop']}"
                                          for r, good in zip(rows, ok, strict=True) if not good)
    return (f"{law}: {sum(ok)}/{len(rows)} within the criterion; position median "
            f"{statistics.median(pos) * 100:.2f} cm, max {max(pos) * 100:.2f} cm; heading median "
            f"{statistics.median(head):.3f} deg, max {max(head):.3f} deg; path ratio median "
            f"{statistics.median(r['path_ratio'] for r in rows):.2f}, max "
            f"{max(r['path_ratio'] for r in rows):.2f}; reverse max "
            f"{max(r['reverse_m'] for r in rows):.2f} m; stops "
            f"{sorted({r['stop'] for r in rows})}{extra}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--laws", nargs="*", default=list(LAWS))
    ap.add_argument("--rows", action="store_true", help="print every run")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scenario override for every run (e.g. limits.max_distance_m=100)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = a.out or Path(tmp)
        for law in a.laws:
            rows = measure(law, a.duration, out, a.set)
            if a.rows:
                for r in rows:
                    print("  " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) and math.isfinite(v)
                                           else f"{k}={v}" for k, v in r.items()))
            print(summary(law, rows), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
