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
and from timing wrappers this command puts around the plant's ``step`` and the log writers
(physics, recording) for the duration of the measurement.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from epivs_mj.config.scenario import Scenario, estimator_of, from_dict

TARGETS = {"exact_steps_per_s": 20_000.0, "points_steps_per_s": 2_000.0, "sweep_speedup_2_workers": 1.6}

EXACT = {"name": "bench_exact", "sensing": "exact", "plant": "kinematic", "duration_s": 20.0,
         "start": {"x": 3.0, "z": -8.0, "phi_deg": 30.0}, "camera": {"rate_hz": 50.0},
         "controller": {"stop_px": 1e-9}}
POINTS = {**EXACT, "name": "bench_points", "sensing": "points"}
RENDERED = {"name": "bench_rendered", "sensing": "rendered", "plant": "mujoco", "duration_s": 6.0,
            "start": {"x": 0.8, "z": -2.5, "phi_deg": 10.0},
            "camera": {"rate_hz": 10.0, "latency_s": 0.1},
            "controller": {"d23_m": 5.0, "d12_m": 5.0, "T_s": 18.0, "stop_px": 0.5,
                           "stop_heading_px": 3.0}}
SWEEP_POINTS = {"name": "bench_sweep", "sensing": "points", "plant": "mujoco", "duration_s": 20.0,
                "start": {"x": 0.8, "z": -2.5, "phi_deg": 10.0},
                "camera": {"rate_hz": 10.0, "latency_s": 0.1}, "points": {"cloud": "paper"},
                "controller": {"d23_m": 5.0, "d12_m": 5.0, "T_s": 18.0, "stop_px": 0.5,
                               "stop_heading_px": 3.0}}


#: A RAM-backed folder for the bench's run records, where the machine has one.
SHM = Path("/dev/shm")


def scratch_root() -> str | None:
    """Where the bench's runs write their records: ``SHM`` when it is a writable folder (its
    fsync is free), else None (the system's temp folder)."""
    return str(SHM) if SHM.is_dir() and os.access(SHM, os.W_OK) else None


def scratch() -> tempfile.TemporaryDirectory:
    """A temporary folder under ``scratch_root`` for the runs of one measurement.

    Each run fsyncs scenario.toml, log.csv and timing.csv inside its timed part; on a shared disk
    those three cost 4-16 ms, a quarter of an exact run's 50 ms, and vary with the other users of
    the disk. In RAM the figures are the loop's own."""
    return tempfile.TemporaryDirectory(prefix="epivs-bench-", dir=scratch_root())


def _median(xs: list[float]) -> float:
    return float(statistics.median(xs)) if xs else float("nan")


def machine() -> dict[str, Any]:
    """Platform, CPU count, Python and package versions, the GL backend and renderer."""
    import importlib.metadata as md

    versions = {}
    for pkg in ("epivs-mj", "mujoco", "numpy", "opencv-python-headless", "matplotlib", "dask", "distributed"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    info: dict[str, Any] = {"platform": platform.platform(), "processor": platform.processor() or
                            platform.machine(), "cpu_count": os.cpu_count(),
                            "python": platform.python_version(), "versions": versions,
                            "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
                            "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS"),
                            "scratch": scratch_root() or tempfile.gettempdir()}
    try:
        from epivs_mj.world.rendering import select_backend

        info["gl_backend"] = select_backend()
        info["gl_renderer"] = _gl_renderer(info["gl_backend"])
    except Exception as exc:  # noqa: BLE001 - report, do not fail the bench
        info["gl_backend"] = None
        info["gl_error"] = f"{type(exc).__name__}: {exc}"
    return info


def _gl_renderer(backend: str) -> str | None:
    """GL_RENDERER of an off-screen context (e.g. 'llvmpipe (LLVM 15.0.7, 256 bits)'), if readable."""
    try:
        from epivs_mj.world.rendering import _context_class

        ctx = _context_class(backend)(16, 16)
        ctx.make_current()
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
        ctx.free()
        return name.decode() if isinstance(name, bytes) else str(name)
    except Exception:  # noqa: BLE001
        return None


def _scn(data: dict, **top: Any) -> Scenario:
    return from_dict({**data, **top}, "bench")


def steps_per_second(data: dict, repeats: int) -> dict[str, Any]:
    """Median control steps per second of whole runs of ``data`` (``loop.run`` into a temp folder)."""
    from epivs_mj.run.loop import run

    rates, walls, steps = [], [], 0
    with scratch() as tmp:
        for r in range(repeats):
            m = run(_scn(data), Path(tmp) / f"r{r}")
            steps = m["steps"]
            walls.append(m["wall_time_s"])
            rates.append(m["steps"] / m["wall_time_s"])
    return {"steps": steps, "wall_s": _median(walls), "steps_per_s": _median(rates),
            "stop_reason": m["stop_reason"]}


def bare_costs(repeats: int) -> dict[str, Any]:
    """MuJoCo physics per 10 Hz control period and one warm onboard frame render (ms)."""
    from epivs_mj.geometry import Pose
    from epivs_mj.world.plant_mujoco import MujocoPlant

    scn = _scn(RENDERED)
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
        out["physics_period_ms"] = _median(phys)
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
            out["render_frame_ms"] = _median(rend)
            out["frame"] = f"{img.shape[1]}x{img.shape[0]}"
        except Exception as exc:  # noqa: BLE001
            out["render_error"] = f"{type(exc).__name__}: {exc}"
    finally:
        plant.close()
    return out


@contextlib.contextmanager
def _timed(obj: Any, name: str, sink: list[float]) -> Iterator[None]:
    """Time every call of ``obj.name`` into ``sink`` (ms) for the duration of the block."""
    orig = getattr(obj, name)

    def wrapper(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return orig(*a, **k)
        finally:
            sink.append((time.perf_counter() - t0) * 1e3)

    setattr(obj, name, wrapper)
    try:
        yield
    finally:
        setattr(obj, name, orig)


def process_cpu_s(pid: int) -> float | None:
    """CPU seconds (user + system) that process ``pid`` has used so far, from /proc (Linux); None
    where there is no /proc entry to read."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@contextlib.contextmanager
def _worker_cpu(sink: list[float]) -> Iterator[None]:
    """Record each render worker's CPU seconds (``process_cpu_s``) just before it is closed."""
    from epivs_mj.world.render_worker import RenderWorker

    close = RenderWorker.close

    def wrapper(self: RenderWorker) -> None:
        cpu = process_cpu_s(self.pid) if self.pid is not None else None
        if cpu is not None:
            sink.append(cpu)
        close(self)

    RenderWorker.close = wrapper
    try:
        yield
    finally:
        RenderWorker.close = close


@contextlib.contextmanager
def _render_worker(on: bool) -> Iterator[None]:
    """Frames one ahead in a render worker (``on``, the default at 100 ms latency) or in-process."""
    old = os.environ.get("EPIVS_MJ_RENDER_WORKER")
    os.environ["EPIVS_MJ_RENDER_WORKER"] = "1" if on else "0"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("EPIVS_MJ_RENDER_WORKER", None)
        else:
            os.environ["EPIVS_MJ_RENDER_WORKER"] = old


def rendered_loop(repeats: int, pipelined: bool = True) -> dict[str, Any]:
    """Per-stage cost per control period of the rendered loop (ms) and its real-time factor.

    ``pipelined``: frames rendered one ahead in a render worker (``render`` is then the wait for
    the frame), else in-process, one after the other."""
    with _render_worker(pipelined):
        out = _rendered_loop(repeats)
    out["pipelined"] = pipelined
    return out


def _rendered_loop(repeats: int) -> dict[str, Any]:
    import csv

    from epivs_mj.outputs import record
    from epivs_mj.run import loop

    try:
        import epivs_mj.sensing.rendered  # noqa: F401
    except Exception as exc:  # noqa: BLE001
        return {"available": False, "error": f"{type(exc).__name__}: {exc}"}
    stages: dict[str, list[float]] = {k: [] for k in ("physics", "render", "tracking", "estimation",
                                                       "control", "recording", "period")}
    rtf, stop = [], ""
    cpu_ms: dict[str, list[float]] = {"main": [], "render worker": []}
    with scratch() as tmp:
        for r in range(max(1, min(repeats, 3))):
            physics: list[float] = []
            writes: list[float] = []
            make_plant = loop.make_plant

            def timed_plant(scn: Scenario, _mk: Callable = make_plant, _sink: list = physics) -> Any:
                plant = _mk(scn)
                orig = plant.step

                def step(n: int) -> None:
                    t0 = time.perf_counter()
                    orig(n)
                    _sink.append((time.perf_counter() - t0) * 1e3)

                plant.step = step
                return plant

            # A run of half the length first: the difference of the two is the cost of the periods
            # alone, without the renderer's start and the start images (I3, I1).
            cpu: list[float] = []  # this process's CPU seconds in the half run and the full one
            worker_cpu: list[float] = []  # and their render workers' (pipelined only)
            with _worker_cpu(worker_cpu):
                c0 = time.process_time()
                half = loop.run(_scn({**RENDERED, "duration_s": RENDERED["duration_s"] / 2}),
                                Path(tmp) / f"h{r}")
                cpu.append(time.process_time() - c0)
                loop.make_plant = timed_plant
                try:
                    with _timed(record.LogWriter, "write", writes):
                        c0 = time.process_time()
                        m = loop.run(_scn(RENDERED), Path(tmp) / f"r{r}")
                        cpu.append(time.process_time() - c0)
                finally:
                    loop.make_plant = make_plant
            stop = m["stop_reason"]
            if m["steps"] == 0:
                return {"available": False, "error": f"{stop}: {m['message']}",
                        "open_loop": open_loop_stages(repeats)}
            with open(Path(tmp) / f"r{r}" / "timing.csv") as f:
                # the periods that the difference of the two runs times (the second half)
                rows = [x for x in csv.DictReader(f) if float(x["t"]) >= half["sim_time_s"]]
            per = {k: _median([float(x[c]) for x in rows]) for k, c in
                   (("render", "render_ms"), ("tracking", "track_ms"), ("estimation", "estimate_ms"),
                    ("control", "control_ms"))}
            steps = m["steps"]
            per["physics"] = sum(physics) / max(1, len(physics))
            per["recording"] = 2.0 * sum(writes) / max(1, len(writes))  # log.csv + timing.csv rows
            periods = max(1, steps - half["steps"])
            per["period"] = (m["wall_time_s"] - half["wall_time_s"]) * 1e3 / periods
            for k, v in per.items():
                stages[k].append(v)
            cpu_ms["main"].append((cpu[1] - cpu[0]) * 1e3 / periods)
            if len(worker_cpu) == 2:  # pipelined: each run's render worker
                cpu_ms["render worker"].append((worker_cpu[1] - worker_cpu[0]) * 1e3 / periods)
            rtf.append(1e3 / (RENDERED["camera"]["rate_hz"] * per["period"]))  # steady state
    med = {k: _median(v) for k, v in stages.items()}
    period = med.pop("period")
    cpu = {k: _median(v) for k, v in cpu_ms.items() if v}
    return {"available": True, "stop_reason": stop, "stages_ms": med, "period_ms": period,
            "other_ms": period - sum(med.values()), "real_time_factor": _median(rtf),
            "render_share": med["render"] / period if period > 0 else None,
            # CPU per period of each process; no schedule of this work on the machine's CPUs can
            # make a period shorter than its sum over their number
            "cpu_ms": cpu, "cpu_floor_ms": sum(cpu.values()) / (os.cpu_count() or 1)}


def open_loop_stages(repeats: int, periods: int = 10) -> dict[str, Any]:
    """Stage costs (ms) of the rendered pipeline on a scripted drive, when the closed loop cannot run.

    Each period: physics (50 steps), render of the onboard camera, corner tracking
    (``vision.Tracker.update``) and estimation (F and epipoles of the I1-I2 pair).
    """
    import numpy as np

    from epivs_mj.geometry import Pose
    from epivs_mj.vision.fundamental import pair_epipoles
    from epivs_mj.vision.tracker import Tracker, VisionParams, centred
    from epivs_mj.world.plant_mujoco import MujocoPlant

    scn = _scn(RENDERED)
    cam = scn.camera.camera
    period = round(1.0 / (scn.camera.rate_hz * scn.sim.timestep_s))
    plant = MujocoPlant(cam, timestep=scn.sim.timestep_s, scene=scn.scene)
    t: dict[str, list[float]] = {"physics": [], "render": [], "tracking": [], "estimation": []}
    try:
        plant.reset(Pose(0.8, -2.5, 0.17))
        plant.set_command(0.3, 0.05)
        tracker = Tracker(VisionParams())
        tracker.start(plant.render("onboard"))
        i1 = tracker.positions()
        for _ in range(periods * max(1, min(repeats, 3))):
            t0 = time.perf_counter()
            plant.step(period)
            t1 = time.perf_counter()
            img = plant.render("onboard")
            t2 = time.perf_counter()
            tracker.update(img)
            t3 = time.perf_counter()
            i2 = tracker.positions()
            common = sorted(i1.keys() & i2.keys())
            if len(common) >= 8:
                pa = centred(np.array([i1[i] for i in common]), cam.width, cam.height)
                pb = centred(np.array([i2[i] for i in common]), cam.width, cam.height)
                pair_epipoles(pa, pb, estimator_of(scn), scn.vision.ransac_px, alpha=scn.controller.alpha_e)
            t4 = time.perf_counter()
            for k, a, b in (("physics", t0, t1), ("render", t1, t2), ("tracking", t2, t3),
                            ("estimation", t3, t4)):
                t[k].append((b - a) * 1e3)
        corners = len(tracker)
    except Exception as exc:  # noqa: BLE001 - report, do not fail the bench
        return {"error": f"{type(exc).__name__}: {exc}"}
    finally:
        plant.close()
    med = {k: _median(v) for k, v in t.items()}
    total = sum(med.values())
    return {"stages_ms": med, "period_ms": total, "tracked_corners": corners,
            "real_time_factor": (period * scn.sim.timestep_s * 1e3) / total if total > 0 else None}


def sweep_speedup(n_runs: int) -> dict[str, Any]:
    """Wall time of a sweep of ``n_runs`` points runs on the MuJoCo plant, 1 and 2 workers."""
    from epivs_mj.config import scenario
    from epivs_mj.studies import sweep

    out: dict[str, Any] = {"runs": n_runs}
    with scratch() as tmp:
        sw = sweep.Sweep(path=Path(tmp) / "bench_sweep.toml", base=Path(tmp) / "base.toml",
                         name="bench_sweep", base_data=scenario.to_dict(_scn(SWEEP_POINTS)),
                         grid={"seed": list(range(n_runs))}, sets={"camera.noise_px": 0.2})
        for workers in (1, 2):
            t0 = time.perf_counter()
            rows = sweep.execute(sw, Path(tmp) / f"w{workers}", workers)
            out[f"wall_s_{workers}_workers"] = time.perf_counter() - t0
            out[f"converged_{workers}_workers"] = sum(bool(r["converged"]) for r in rows)
            out[f"run_wall_s_median_{workers}_workers"] = _median(
                [float(r["wall_time_s"]) for r in rows if r["wall_time_s"] is not None])
    out["speedup"] = out["wall_s_1_workers"] / out["wall_s_2_workers"]
    return out


def bench(repeats: int = 3, sweep_runs: int = 0) -> dict[str, Any]:
    """Every measurement of the module, as one JSON-ready dict."""
    res: dict[str, Any] = {"machine": machine(), "repeats": repeats}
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
