"""Command line: ``epivs-mj run SCENARIO --out DIR [--set KEY=VALUE ...]`` and friends.

SCENARIO is a file or the name of a shipped scenario (``lab_direct``, ``paper/fig8_noise``;
``epivs-mj scenarios`` lists them).

Exit codes: 0 the run converged, 1 it ended without converging, 2 bad input (one line on stderr,
no traceback), 130 / 143 interrupted by SIGINT / SIGTERM. A file that cannot be written (a full
disk, an I/O error, a read-only or vanished folder) is one line, ``cannot write PATH: REASON``,
and exit 1; plots or a video not written do not change a run's exit code.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import textwrap
import time
from pathlib import Path
from typing import TYPE_CHECKING

from epivs_mj.config import shipped

# Only the standard library here: ``main`` starts a rendered run's render worker before the
# scenario and the simulation are imported (``render_worker.prestart``).
from epivs_mj.outputs import plot_worker, record

if TYPE_CHECKING:
    from epivs_mj.config.scenario import Scenario
    from epivs_mj.run.loop import Run

EXIT_CONVERGED, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(Exception):
    """A user error: printed as one line, exit 2."""


class _Signals:
    """Turns SIGINT/SIGTERM into a flag the loop polls, so a run stops cleanly and keeps its log."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __enter__(self) -> _Signals:
        self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _handle(self, signum: int, frame: object) -> None:
        self.signum = signum

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    def __call__(self) -> bool:
        return self.signum is not None


def _run(scn: Scenario, out: Path,
         args: argparse.Namespace) -> tuple[Run, int | None, record.WriteError | None]:
    """The run itself, with its progress bar and signal handling; returns it (``metrics``, None
    when it never started), the signal that stopped it (None if none did) and the file it could
    not write before it started or after it ended (scenario.toml, log.csv, metrics.json)."""
    from epivs_mj.run.loop import Run

    video = out / "video.mp4" if args.video else None
    progress = None
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=round(scn.duration_s, 1), unit="sim s", leave=False, file=sys.stderr)

        def progress(t: float) -> None:
            bar.n = round(min(t, scn.duration_s), 1)
            bar.refresh() if int(t * 10) % 10 == 0 else None

    error = None
    with _Signals() as sig:
        r = Run(scn, out, should_stop=sig, progress=progress, video=video, video_fps=args.video_fps)
        try:
            r.execute()
        except record.WriteError as exc:
            error = exc
    if bar is not None:
        bar.close()
    return r, sig.signum, error


def _plots(out: Path, args: argparse.Namespace, plotter: plot_worker.PlotWorker | None) -> str:
    """Draw the run's plots; '' or the line that says which could not be written."""
    try:
        plot_worker.plots_of(out, tuple(args.plot_format or ["png"]), plotter)
    except OSError as exc:  # a converged run stays converged: said, not failed
        return f"plots not written: {exc.filename}: {exc.strerror}" if exc.filename else \
            f"plots not written: {exc}"
    return ""


def _os_line(exc: OSError) -> str:
    """One line for an OSError: ``cannot write PATH: REASON`` (``record.WriteError``), else
    ``PATH: REASON``."""
    if isinstance(exc, record.WriteError) or exc.filename is None:
        return str(exc)
    return f"{exc.filename}: {exc.strerror}"


def _scenario(args: argparse.Namespace) -> Scenario:
    """The scenario ``args.scenario`` names (a file or a shipped name), ``--set`` applied and
    checked runnable."""
    from epivs_mj.api import load

    return load(args.scenario, args.set or ())


def cmd_run(args: argparse.Namespace) -> int:
    scn = _scenario(args)
    if args.video_fps is not None and not args.video_fps > 0.0:
        raise BadInput(f"--video-fps: must be > 0, got {args.video_fps:g}")
    out = record.prepare_out(args.out)
    t0 = time.perf_counter()
    # imports matplotlib while the run goes on, then draws the plots (epivs_mj.outputs.plot_worker)
    plotter = None if args.no_plots else plot_worker.start()
    try:
        r, signum, error = _run(scn, out, args)
    except BaseException:
        if plotter is not None:
            plotter.close(wait_s=0.0)
        raise
    metrics, notes = r.metrics, list(r.unwritten)
    if metrics is None:  # scenario.toml or log.csv could not be written: no run
        if plotter is not None:
            plotter.close(wait_s=0.0)
        print(f"epivs-mj: error: {error}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    recorded = error is None and metrics["stop_reason"] != "write_failed"
    if not args.no_plots and metrics["steps"] > 0 and recorded:
        notes.append(_plots(out, args, plotter))
    elif plotter is not None:  # nothing to draw: no period, or the records failed
        plotter.close(wait_s=0.0)
    if metrics["stop_reason"] in ("too_few_features", "aligned_start", "degenerate_geometry") and \
            metrics["steps"] == 0:  # the start itself is unusable: bad input
        print(f"epivs-mj: error: {args.scenario}: {metrics['message']}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.quiet:
        fe = metrics["final_error"]
        print(f"{scn.name}: {metrics['stop_reason']} after {metrics['sim_time_s']:.2f} s sim "
              f"({_settled(metrics)}), position error {fe['position_m'] * 100:.2f} cm, heading error "
              f"{fe['heading_deg']:.3f} deg, wall {time.perf_counter() - t0:.2f} s -> {out}")
    for line in metrics["notes"]:  # what the law says of this run (e.g. a T_s it cannot keep)
        print(f"epivs-mj: note: {line}", file=sys.stderr)
    for line in metrics["faults"]["incidents"]:  # machine faults the run mended (a render worker)
        print(f"epivs-mj: {line}", file=sys.stderr)
    if metrics["stop_reason"] == "error":
        print(f"epivs-mj: run failed: {metrics['message']}", file=sys.stderr)
    if metrics["stop_reason"] == "write_failed":  # log.csv or timing.csv: kept to their last row
        print(f"epivs-mj: error: {metrics['message']}", file=sys.stderr)
    if error is not None:  # metrics.json
        print(f"epivs-mj: error: {error}", file=sys.stderr)
    for line in filter(None, notes):  # the video, the plots
        print(f"epivs-mj: {line}", file=sys.stderr)
    if signum is not None:
        return 128 + signum
    if error is not None:
        return EXIT_NOT_CONVERGED
    return EXIT_CONVERGED if metrics["converged"] else EXIT_NOT_CONVERGED


def _settled(m: dict) -> str:
    """The summary line's timing: settle_s (the time to the stop) and its two steps."""
    if m.get("settle_s") is None:
        return "settle_s none"
    steps = (f": step 1 {m['step1_s']:.2f} s, step 2 {m['step2_s']:.2f} s"
             if m.get("step1_s") is not None and m.get("step2_s") is not None else "")
    return f"settle_s {m['settle_s']:.2f}{steps}"


def cmd_teach(args: argparse.Namespace) -> int:
    """Drive a route's waypoints and store its key images (``epivs_mj.route.teach``)."""
    from epivs_mj.route.teach import TeachError, teach

    scn = _scenario(args)
    if not scn.route.waypoints:
        raise BadInput(f"{args.scenario}: route.waypoints: a path to teach is needed")
    if scn.plant != "mujoco":
        raise BadInput(f"{args.scenario}: plant: key images are rendered on the mujoco plant")
    out = record.prepare_out(args.out)
    t0 = time.perf_counter()
    try:
        route = teach(scn, images=True, out=out)
    except TeachError as exc:
        print(f"epivs-mj: teach failed: {exc}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    except OSError as exc:  # keys.json or a key image: a full disk, a read-only folder
        print(f"epivs-mj: error: {_os_line(exc)}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    print(f"{scn.name}: {len(route.keys)} keys over {len(route.path)} taught poses, wall "
          f"{time.perf_counter() - t0:.2f} s -> {out / 'keys.json'}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    run_dir = Path(args.run_dir)
    if not (run_dir / "log.csv").is_file():
        raise BadInput(f"{run_dir}: no log.csv in this folder")
    try:
        files = plot_worker.plots_of(run_dir, tuple(args.plot_format or ["png"]), plot_worker.start())
    except OSError as exc:
        print(f"epivs-mj: error: {_os_line(exc)}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    print(f"{len(files)} plots in {run_dir / 'plots'}")
    return 0


def cmd_keys(args: argparse.Namespace) -> int:
    from epivs_mj.config.scenario import keys_markdown

    print(keys_markdown(), end="")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    scn = _scenario(args)
    print(f"{args.scenario}: ok ({scn.sensing} sensing, {scn.plant} plant)")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    """List the shipped scenarios and sweeps with their descriptions."""
    entries = shipped.catalog()
    if not entries:  # an install without its data
        raise BadInput(f"no shipped scenarios in {shipped.scenarios_dir()}")
    width = max(len(e.name) for e in entries) + 4
    for kind, title in (("scenario", "scenarios (epivs-mj run NAME)"),
                        ("sweep", "sweeps (epivs-mj sweep NAME)")):
        print(f"{title}:")
        for e in entries:
            if e.kind == kind:
                print(textwrap.fill(e.description, 132, break_on_hyphens=False,
                                    initial_indent=f"  {e.name:<{width - 2}}",
                                    subsequent_indent=" " * width))
    print(f"in {shipped.scenarios_dir()}")
    return 0


def version() -> str:
    """The installed package's version (its metadata), else the source tree's."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("epivs-mj")
    except PackageNotFoundError:  # pragma: no cover - a checkout on sys.path, not installed
        from epivs_mj import __version__

        return __version__


class _VersionAction(argparse.Action):
    """``--version``, which looks the version up only when asked (importlib.metadata: ~20 ms)."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS,
                 default: str = argparse.SUPPRESS, help: str = "show the version and exit") -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        print(f"{parser.prog} {version()}")
        parser.exit()


#: Commands defined here; the others (``MODULE_COMMANDS``) register from their own modules.
OWN_COMMANDS = ("run", "teach", "plot", "keys", "check", "scenarios")
MODULE_COMMANDS = ("sweep", "bench", "reproduce")


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command; for ``argv`` naming one of ``OWN_COMMANDS``, without the
    modules of the others (their imports: ~35 ms before a run starts)."""
    p = argparse.ArgumentParser(prog="epivs-mj", description=__doc__.splitlines()[0])
    p.add_argument("--version", action=_VersionAction)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run one scenario headless")
    r.add_argument("scenario", help="scenario TOML file, or a shipped scenario's name (lab_direct)")
    r.add_argument("--out", required=True, help="run folder (log.csv, metrics.json, ...)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a dotted key, e.g. --set camera.noise_px=0.5")
    r.add_argument("--quiet", action="store_true", help="no progress bar or summary line")
    r.add_argument("--no-plots", action="store_true", help="do not write plots/ at the end")
    r.add_argument("--plot-format", action="append", default=None, choices=("png", "svg", "pdf"),
                   help="plot file format (repeatable; default png)")
    r.add_argument("--video", action="store_true",
                   help="also write video.mp4: onboard view with corners and epipoles, external view "
                   "with the path, one frame per control period (H.264)")
    r.add_argument("--video-fps", type=float, default=None, metavar="FPS",
                   help="frame rate of video.mp4 (default: camera.rate_hz, i.e. real time)")
    r.set_defaults(func=cmd_run)

    t = sub.add_parser("teach", help="drive a route's waypoints and store its key images")
    t.add_argument("scenario", help="scenario TOML file with [route] waypoints, or a shipped name")
    t.add_argument("--out", required=True, help="folder for keys.json and the key images")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    t.set_defaults(func=cmd_teach)

    pl = sub.add_parser("plot", help="rebuild a run's plots/ from its log.csv")
    pl.add_argument("run_dir")
    pl.add_argument("--plot-format", action="append", default=None, choices=("png", "svg", "pdf"))
    pl.set_defaults(func=cmd_plot)

    k = sub.add_parser("keys", help="print the table of every scenario key (markdown)")
    k.set_defaults(func=cmd_keys)

    c = sub.add_parser("check", help="validate a scenario file")
    c.add_argument("scenario", help="scenario TOML file, or a shipped scenario's name")
    c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    c.set_defaults(func=cmd_check)

    sc = sub.add_parser("scenarios", help="list the shipped scenarios and sweeps")
    sc.set_defaults(func=cmd_scenarios)

    command = next((a for a in argv or () if not a.startswith("-")), None)
    if command not in OWN_COMMANDS:  # a module's command, a typo, or --help: all of them
        for name in MODULE_COMMANDS:
            importlib.import_module(f"{__package__}.studies.{name}").add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if args.func is cmd_run:  # its render worker imports while this process reads the scenario
        from epivs_mj.world.render_worker import prestart

        prestart(args.scenario, args.set)
    try:
        return _dispatch(args)
    finally:
        if args.func is cmd_run:
            from epivs_mj.world.render_worker import drop_prestarted

            drop_prestarted()


def _dispatch(args: argparse.Namespace) -> int:
    """Run the command; bad input is one line and exit 2."""
    from epivs_mj.config.keys import RouteError
    from epivs_mj.config.scenario import ScenarioError

    try:
        return args.func(args)
    except (ScenarioError, BadInput, record.OutputFolderError, RouteError) as exc:
        print(f"epivs-mj: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("epivs-mj: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (``epivs-mj scenarios | head``): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second one at exit
        return 141



if __name__ == "__main__":  # pragma: no cover
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
