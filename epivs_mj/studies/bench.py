"""``epivs-mj bench [--json] [--repeats N] [--sweep-runs N]``: where the time of a run goes.

Measures, each the median of ``--repeats``:

* control steps per second of whole runs (``loop.run``: sensing, controller, plant, log.csv) in the
  ``exact`` and ``points`` modes on the kinematic plant (targets: 20,000 and 2,000 steps/s);
* the MuJoCo plant's physics per control period (10 Hz: 50 steps of 2 ms) and one bare frame render
  of the onboard camera (640x480, warm renderer);
* the rendered loop's per-stage cost per control period (physics, render, tracking, estimation,
  control, recording) and its real-time factor, when ``sensing = "rendered"`` works here, pipelined
  (frames rendered one ahead in a render worker, the default at this 100 ms latency) and
  in-process (one repeat), each with its ratio to the bare frame; the
  period's total is the wall time of a 6 s run less that of a 3 s run over their difference in
  periods, so that neither the renderer's start nor the start images (I3, I1) are in it; the CPU
  time per period of this process and of the render worker, taken the same way (``cpu_ms``), and
  their sum over the machine's CPUs (``cpu_floor_ms``), the shortest period any schedule of that
  work could reach here;
* with ``--sweep-runs N``: a sweep of N ``points`` runs on the MuJoCo plant on 1 and on 2 workers
  (target: 2 workers at least 1.6x faster).

Prints the machine (platform, CPU count), the GL backend and renderer, and the package versions.
The runs write their records into a RAM-backed folder (/dev/shm) where there is one (``scratch``):
the fsyncs of a run's records on a shared disk are a quarter of an exact run and vary by the run.
Stage costs of the rendered loop come from ``timing.csv`` (render, tracking, estimation, control)
and from what the bench hands the run to build (``studies.bench_rendered``): a plant whose ``step``
is timed (physics) and a log writer whose ``write`` is timed (recording). The scenarios, the
scratch folder and the machine's description are in ``studies.bench_setup``.
"""


from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from epivs_mj.studies import bench_setup
from epivs_mj.studies.bench_rendered import open_loop_stages, rendered_loop
from epivs_mj.studies.bench_setup import EXACT, POINTS, RENDERED, SWEEP_POINTS, bench_scenario, median
from epivs_mj.world.render_worker import process_cpu_s

#: Names kept importable from here (tests and users); each lives in its bench_* module.
__all__ = ["EXACT", "POINTS", "RENDERED", "SWEEP_POINTS", "TARGETS", "add_parser", "bare_costs", "bench",
           "cmd_bench", "open_loop_stages", "process_cpu_s", "rendered_loop", "steps_per_second",
           "sweep_speedup"]

TARGETS = {"exact_steps_per_s": 20_000.0, "points_steps_per_s": 2_000.0, "sweep_speedup_2_workers": 1.6}


def steps_per_second(data: dict, repeats: int) -> dict[str, Any]:
    """Median control steps per second of whole runs of ``data`` (``loop.run`` into a temp folder)."""
    from epivs_mj.run.loop import run

    rates, walls, steps = [], [], 0
    with bench_setup.scratch() as tmp:
        for r in range(repeats):
            m = run(bench_scenario(data), Path(tmp) / f"r{r}")
            steps = m["steps"]
            walls.append(m["wall_time_s"])
            rates.append(m["steps"] / m["wall_time_s"])
    return {"steps": steps, "wall_s": median(walls), "steps_per_s": median(rates),
            "stop_reason": m["stop_reason"]}


def bare_costs(repeats: int) -> dict[str, Any]:
    """MuJoCo physics per 10 Hz control period and one warm onboard frame render (ms)."""
    from epivs_mj.geometry import Pose
    from epivs_mj.world.plant_mujoco import MujocoPlant

    scn = bench_scenario(RENDERED)
    period = round(1.0 / (scn.camera.rate_hz * scn.sim.timestep_s))
    plant = MujocoPlant(scn.camera.camera, timestep=scn.sim.timestep_s, scene=scn.scene)
    out: dict[str, Any] = {"period_steps": period}
    try:
        plant.reset(Pose(0.8, -2.5, 0.17))
        plant.set_command(0.2, 0.05)
        phys = []
        for _ in range(max(5, repeats)):
            t0 = time.perf_counter()
            plant.step(period)
            phys.append((time.perf_counter() - t0) * 1e3)
        out["physics_period_ms"] = median(phys)
        try:
            t0 = time.perf_counter()
            img = plant.render("onboard")
            out["render_first_ms"] = (time.perf_counter() - t0) * 1e3
            rend = []
            for _ in range(max(5, repeats)):
                plant.step(period)
                t0 = time.perf_counter()
                plant.render("onboard")
                rend.append((time.perf_counter() - t0) * 1e3)
            out["render_frame_ms"] = median(rend)
            out["frame"] = f"{img.shape[1]}x{img.shape[0]}"
        except Exception as exc:  # noqa: BLE001
            out["render_error"] = f"{type(exc).__name__}: {exc}"
    finally:
        plant.close()
    return out


def sweep_speedup(n_runs: int) -> dict[str, Any]:
    """Wall time of a sweep of ``n_runs`` points runs on the MuJoCo plant, 1 and 2 workers."""
    from epivs_mj.config import scenario
    from epivs_mj.studies import sweep

    out: dict[str, Any] = {"runs": n_runs}
    with bench_setup.scratch() as tmp:
        sw = sweep.Sweep(path=Path(tmp) / "bench_sweep.toml", base=Path(tmp) / "base.toml",
                         name="bench_sweep", base_data=scenario.to_dict(bench_scenario(SWEEP_POINTS)),
                         grid={"seed": list(range(n_runs))}, sets={"camera.noise_px": 0.2})
        for workers in (1, 2):
            t0 = time.perf_counter()
            rows = sweep.execute(sw, Path(tmp) / f"w{workers}", workers)
            out[f"wall_s_{workers}_workers"] = time.perf_counter() - t0
            out[f"converged_{workers}_workers"] = sum(bool(r["converged"]) for r in rows)
            out[f"run_wall_s_median_{workers}_workers"] = median(
                [float(r["wall_time_s"]) for r in rows if r["wall_time_s"] is not None])
    out["speedup"] = out["wall_s_1_workers"] / out["wall_s_2_workers"]
    return out


def bench(repeats: int = 3, sweep_runs: int = 0) -> dict[str, Any]:
    """Every measurement of the module, as one JSON-ready dict."""
    res: dict[str, Any] = {"machine": bench_setup.machine(), "repeats": repeats}
    res["exact"] = steps_per_second(EXACT, repeats)
    res["points"] = steps_per_second(POINTS, repeats)
    res["mujoco"] = bare_costs(repeats)
    res["rendered"] = rendered_loop(repeats, pipelined=True)
    res["rendered_in_process"] = rendered_loop(1, pipelined=False)
    frame = res["mujoco"].get("render_frame_ms")
    for key in ("rendered", "rendered_in_process"):
        r = res[key]
        r["bare_frame_ms"] = frame
        r["ratio_to_frame"] = (r["period_ms"] / frame if r.get("available") and frame else None)
    from epivs_mj.studies.bench_camera import camera_costs

    try:
        res["camera"] = camera_costs()
    except Exception as exc:  # noqa: BLE001 - no renderer here: the rest of the figures stand
        res["camera"] = {"error": f"{type(exc).__name__}: {exc}"}
    from epivs_mj.studies.bench_features import front_costs

    try:
        res["features"] = front_costs()
    except Exception as exc:  # noqa: BLE001 - as the camera's
        res["features"] = {"error": f"{type(exc).__name__}: {exc}"}
    if sweep_runs > 0:
        res["sweep"] = sweep_speedup(sweep_runs)
    res["targets"] = {k: {"target": v} for k, v in TARGETS.items()}
    res["targets"]["exact_steps_per_s"]["value"] = res["exact"]["steps_per_s"]
    res["targets"]["points_steps_per_s"]["value"] = res["points"]["steps_per_s"]
    res["targets"]["sweep_speedup_2_workers"]["value"] = res.get("sweep", {}).get("speedup")
    for t in res["targets"].values():
        t["met"] = None if t["value"] is None else bool(t["value"] >= t["target"])
    return res


def _text(res: dict[str, Any]) -> str:
    m = res["machine"]
    lines = [f"machine: {m['platform']}, {m['cpu_count']} CPUs, Python {m['python']}",
             f"GL: {m.get('gl_backend')} ({m.get('gl_renderer') or m.get('gl_error', '?')}), "
             f"LP_NUM_THREADS={m.get('LP_NUM_THREADS')}",
             "versions: " + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v),
             f"median of {res['repeats']} repeats; run records in {m.get('scratch')}"]
    for mode in ("exact", "points"):
        r = res[mode]
        lines.append(f"{mode:7s} (kinematic): {r['steps_per_s']:10.0f} control steps/s "
                     f"({r['steps']} steps in {r['wall_s'] * 1e3:.1f} ms)")
    mj = res["mujoco"]
    lines.append(f"mujoco physics per 10 Hz period ({mj['period_steps']} steps): "
                 f"{mj['physics_period_ms']:.3f} ms")
    if "render_frame_ms" in mj:
        lines.append(f"onboard frame {mj['frame']}: {mj['render_frame_ms']:.2f} ms (first, with context: "
                     f"{mj['render_first_ms']:.1f} ms)")
    else:
        lines.append(f"onboard frame: {mj.get('render_error')}")
    rl = res["rendered"]
    if rl["available"]:
        for key, what in (("rendered", "pipelined (render worker, one frame ahead)"),
                          ("rendered_in_process", "in-process (render, then vision)")):
            r = res.get(key)
            if not r or not r.get("available"):
                continue
            st = ", ".join(f"{k} {v:.2f}" for k, v in r["stages_ms"].items())
            lines.append(f"rendered loop, {what}, per period (ms): {st}; other {r['other_ms']:.2f}; "
                         f"total {r['period_ms']:.2f}, real-time factor {r['real_time_factor']:.2f}")
            if r.get("cpu_ms"):
                cpu = ", ".join(f"{k} {v:.2f}" for k, v in r["cpu_ms"].items())
                lines.append(f"  CPU per period (ms): {cpu}; no schedule on {m['cpu_count']} CPUs beats "
                             f"{r['cpu_floor_ms']:.2f}")
            if r.get("ratio_to_frame"):
                lines.append(f"  period {r['period_ms']:.2f} ms / bare frame {r['bare_frame_ms']:.2f} ms "
                             f"= {r['ratio_to_frame']:.2f}x (target 1.5x)")
    else:
        lines.append(f"rendered loop: not available ({rl['error']})")
        ol = rl.get("open_loop", {})
        if "stages_ms" in ol:
            st = ", ".join(f"{k} {v:.2f}" for k, v in ol["stages_ms"].items())
            lines.append(f"  open-loop rendered pipeline per period (ms): {st}; total {ol['period_ms']:.2f}, "
                         f"real-time factor {ol['real_time_factor']:.2f} ({ol['tracked_corners']} corners)")
    cam = res.get("camera", {})
    if "extra_ms" in cam:
        from epivs_mj.studies.bench_camera import text

        lines += text(cam)
    elif cam:
        lines.append(f"real camera: not measured ({cam['error']})")
    fe = res.get("features", {})
    if "error" in fe:
        lines.append(f"image front end: not measured ({fe['error']})")
    elif fe:
        from epivs_mj.studies.bench_features import text as features_text

        lines += features_text(fe)
    if "sweep" in res:
        s = res["sweep"]
        lines.append(f"sweep of {s['runs']} points runs on mujoco: 1 worker {s['wall_s_1_workers']:.2f} s, "
                     f"2 workers {s['wall_s_2_workers']:.2f} s, speedup {s['speedup']:.2f}x")
    for k, t in res["targets"].items():
        if t["value"] is not None:
            verdict = "met" if t["met"] else "MISSED"
            lines.append(f"target {k}: {t['value']:.2f} vs {t['target']:g} -> {verdict}")
    return "\n".join(lines)


def cmd_bench(args: argparse.Namespace) -> int:
    """``epivs-mj bench``: print the measurements (text, or JSON with ``--json``)."""
    from epivs_mj.config.scenario import ScenarioError

    if args.repeats < 1:
        raise ScenarioError(f"--repeats: must be >= 1, got {args.repeats}")
    if args.sweep_runs < 0:
        raise ScenarioError(f"--sweep-runs: must be >= 0, got {args.sweep_runs}")
    res = bench(args.repeats, args.sweep_runs)
    print(json.dumps(res, indent=2) if args.json else _text(res))
    sys.stdout.flush()
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``bench`` on the CLI's subparsers."""
    p = subparsers.add_parser("bench", help="measure per-stage costs and steps per second")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--repeats", type=int, default=3, help="repeats of each measurement (median)")
    p.add_argument("--sweep-runs", type=int, default=0, metavar="N",
                   help="also time a sweep of N points runs on the mujoco plant, 1 vs 2 workers")
    p.set_defaults(func=cmd_bench)
    return p

