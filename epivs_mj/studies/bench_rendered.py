"""The rendered loop's cost per control period, stage by stage, for ``epivs-mj bench``.

Pipelined (frames rendered one ahead in a render worker, the default at 100 ms latency) or
in-process. The period's total is the wall time of a 6 s run less that of a 3 s run over their
difference in periods, so that neither the renderer's start nor the start images (I3, I1) are in
it; the CPU time per period of this process and of the render worker is taken the same way.

Stage costs come from ``timing.csv`` (render, tracking, estimation, control) and from what the run
is handed to build (``loop.run``'s ``plant_factory``, ``log_writer`` and ``render_worker``): a
plant whose ``step`` is timed (physics), a log writer whose ``write`` is timed (recording), and a
render worker made here, whose CPU seconds the run's close leaves in its ``cpu_s``. Nothing is
patched. When the closed loop cannot run here, ``open_loop_stages`` times the rendered pipeline on
a scripted drive.
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from epivs_mj.config.scenario import Scenario, estimator_of
from epivs_mj.outputs import record
from epivs_mj.studies.bench_setup import RENDERED, bench_scenario, median, scratch

#: The stages of a period (ms), in the order they are reported.
STAGES = ("physics", "render", "tracking", "estimation", "control", "recording")


class TimedPlant:
    """A plant whose ``step`` calls are timed into ``sink`` (ms); everything else, attributes set
    included, is the wrapped plant's."""

    def __init__(self, plant: Any, sink: list[float]):
        object.__setattr__(self, "_plant", plant)
        object.__setattr__(self, "_sink", sink)

    def step(self, n: int) -> None:
        t0 = time.perf_counter()
        self._plant.step(n)
        self._sink.append((time.perf_counter() - t0) * 1e3)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._plant, name, value)


def timed_plants(sink: list[float]) -> Callable[[Scenario], TimedPlant]:
    """A ``plant_factory`` for ``loop.run``: the scenario's plant, its steps timed into ``sink``."""
    from epivs_mj.world.plants import make_plant

    return lambda s: TimedPlant(make_plant(s), sink)


def timed_log_writer(sink: list[float]) -> type[record.LogWriter]:
    """A ``log_writer`` for ``loop.run``: ``record.LogWriter`` with each ``write`` timed into ``sink``
    (ms), for log.csv and timing.csv alike."""

    class TimedLogWriter(record.LogWriter):
        def write(self, row: dict) -> None:
            t0 = time.perf_counter()
            try:
                super().write(row)
            finally:
                sink.append((time.perf_counter() - t0) * 1e3)

    return TimedLogWriter


def _run(data: dict, out: Path, pipelined: bool, **kw: Any) -> tuple[dict, float, float | None]:
    """``loop.run`` of ``data`` with frames one ahead in a render worker made here (``pipelined``)
    or in-process; its metrics, this process's CPU seconds and the render worker's (None without)."""
    from epivs_mj.run import loop
    from epivs_mj.world.render_worker import for_scenario

    c0 = time.process_time()
    s = bench_scenario(data)
    worker = for_scenario(s, s.sim.timestep_s) if pipelined else None
    m = loop.run(s, out, render_worker=worker, **kw)
    return m, time.process_time() - c0, worker.cpu_s if worker is not None else None


def _period_stages(tmp: Path, r: int, pipelined: bool) -> dict[str, Any]:
    """One repeat: a half run, then the full one with its physics and recording timed; the stages,
    the period and the CPU per period (ms), or ``metrics`` alone when the loop did not run."""
    physics: list[float] = []
    writes: list[float] = []
    # A run of half the length first: the difference of the two is the cost of the periods
    # alone, without the renderer's start and the start images (I3, I1).
    half, cpu_half, worker_half = _run({**RENDERED, "duration_s": RENDERED["duration_s"] / 2},
                                       tmp / f"h{r}", pipelined)
    m, cpu_full, worker_full = _run(RENDERED, tmp / f"r{r}", pipelined,
                                    plant_factory=timed_plants(physics), log_writer=timed_log_writer(writes))
    if m["steps"] == 0:
        return {"metrics": m}
    with open(tmp / f"r{r}" / "timing.csv") as f:
        # the periods that the difference of the two runs times (the second half)
        rows = [x for x in csv.DictReader(f) if float(x["t"]) >= half["sim_time_s"]]
    per = {k: median([float(x[c]) for x in rows]) for k, c in
           (("render", "render_ms"), ("tracking", "track_ms"), ("estimation", "estimate_ms"),
            ("control", "control_ms"))}
    per["physics"] = sum(physics) / max(1, len(physics))
    per["recording"] = 2.0 * sum(writes) / max(1, len(writes))  # log.csv + timing.csv rows
    periods = max(1, m["steps"] - half["steps"])
    per["period"] = (m["wall_time_s"] - half["wall_time_s"]) * 1e3 / periods
    cpu = {"main": (cpu_full - cpu_half) * 1e3 / periods}
    workers = [c for c in (worker_half, worker_full) if c is not None]
    if len(workers) == 2:  # pipelined: each run's render worker
        cpu["render worker"] = (workers[1] - workers[0]) * 1e3 / periods
    return {"metrics": m, "stages": per, "cpu_ms": cpu}


def rendered_loop(repeats: int, pipelined: bool = True) -> dict[str, Any]:
    """Per-stage cost per control period of the rendered loop (ms) and its real-time factor.

    ``pipelined``: frames rendered one ahead in a render worker (``render`` is then the wait for
    the frame), else in-process, one after the other."""
    try:
        import epivs_mj.sensing.rendered  # noqa: F401
    except Exception as exc:  # noqa: BLE001
        return {"available": False, "error": f"{type(exc).__name__}: {exc}", "pipelined": pipelined}
    stages: dict[str, list[float]] = {k: [] for k in (*STAGES, "period")}
    rtf, stop = [], ""
    cpu_ms: dict[str, list[float]] = {"main": [], "render worker": []}
    with scratch() as tmp:
        for r in range(max(1, min(repeats, 3))):
            one = _period_stages(Path(tmp), r, pipelined)
            m = one["metrics"]
            stop = m["stop_reason"]
            if "stages" not in one:
                return {"available": False, "error": f"{stop}: {m['message']}",
                        "open_loop": open_loop_stages(repeats), "pipelined": pipelined}
            for k, v in one["stages"].items():
                stages[k].append(v)
            for k, v in one["cpu_ms"].items():
                cpu_ms[k].append(v)
            rtf.append(1e3 / (RENDERED["camera"]["rate_hz"] * one["stages"]["period"]))  # steady state
    med = {k: median(v) for k, v in stages.items()}
    period = med.pop("period")
    cpu = {k: median(v) for k, v in cpu_ms.items() if v}
    return {"available": True, "stop_reason": stop, "stages_ms": med, "period_ms": period,
            "other_ms": period - sum(med.values()), "real_time_factor": median(rtf),
            "render_share": med["render"] / period if period > 0 else None,
            # CPU per period of each process; no schedule of this work on the machine's CPUs can
            # make a period shorter than its sum over their number
            "cpu_ms": cpu, "cpu_floor_ms": sum(cpu.values()) / (os.cpu_count() or 1),
            "pipelined": pipelined}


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

    s = bench_scenario(RENDERED)
    cam = s.camera.camera
    period = round(1.0 / (s.camera.rate_hz * s.sim.timestep_s))
    plant = MujocoPlant(cam, timestep=s.sim.timestep_s, scene=s.scene)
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
                pair_epipoles(pa, pb, estimator_of(s), s.vision.ransac_px, alpha=s.controller.alpha_e)
            t4 = time.perf_counter()
            for k, a, b in (("physics", t0, t1), ("render", t1, t2), ("tracking", t2, t3),
                            ("estimation", t3, t4)):
                t[k].append((b - a) * 1e3)
        corners = len(tracker)
    except Exception as exc:  # noqa: BLE001 - report, do not fail the bench
        return {"error": f"{type(exc).__name__}: {exc}"}
    finally:
        plant.close()
    med = {k: median(v) for k, v in t.items()}
    total = sum(med.values())
    return {"stages_ms": med, "period_ms": total, "tracked_corners": corners,
            "real_time_factor": (period * s.sim.timestep_s * 1e3) / total if total > 0 else None}
