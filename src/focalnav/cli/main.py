"""``focalnav`` command line: ``list``, ``reproduce``, ``report``, ``ppa kernels``, ``ppa run``,
``world scenarios``, ``world render``, ``world record``.

The CLI only parses arguments and prints; every command calls one library function. Errors a
user can cause (:class:`~focalnav.core.errors.FocalnavError`, and ``OSError`` such as an
unwritable output folder) are printed as one line ``focalnav: error: <message>`` on stderr
with exit status 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from focalnav import __version__
from focalnav.core.errors import FocalnavError

EXIT_OK = 0
EXIT_FAILED = 1  # the run finished but some trials or figures failed
EXIT_ERROR = 2  # bad input, bad files, usage errors
EXIT_INTERRUPTED = 130  # SIGINT (Ctrl-C)
EXIT_TERMINATED = 143  # SIGTERM: 128 + 15, handled like Ctrl-C

#: Options naming files or folders a command writes: every leaf command that has one also gets
#: ``--overwrite`` (the output policy of :mod:`focalnav.core.output` refuses existing targets
#: otherwise). A command whose outputs have other names sets ``writes_outputs=True`` with
#: ``set_defaults`` (or adds its own ``--overwrite``).
#: Bounds of frame counts a user asks for (each frame is rendered and simulated: minutes and
#: hundreds of MB beyond these).
MAX_LATENCY_FRAMES = 1000
MAX_RENDER_FRAMES = 200  # world.preview.render_preview's bound

OUTPUT_OPTION_DESTS = frozenset({"out", "mcap", "tum", "kitti", "euroc", "debug"})
OVERWRITE_HELP = ("replace existing output files and write into a non-empty output folder"
                  " (refused otherwise; a symbolic link at a target is replaced, never followed)")


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when the process receives SIGTERM, so a run stops exactly as
    on Ctrl-C (finished trials kept, the run marked interrupted), then exits 143."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated()


def _leaf_parsers(parser: argparse.ArgumentParser):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield parser
    for action in subs:
        for child in dict.fromkeys(action.choices.values()):
            yield from _leaf_parsers(child)


def add_overwrite_options(parser: argparse.ArgumentParser) -> None:
    """Give every leaf command that writes outputs an ``--overwrite`` flag (see
    :data:`OUTPUT_OPTION_DESTS`); commands that already define one keep theirs."""
    for leaf in _leaf_parsers(parser):
        dests = {a.dest for a in leaf._actions}
        if "overwrite" in dests:
            continue
        if dests & OUTPUT_OPTION_DESTS or leaf.get_default("writes_outputs"):
            leaf.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)

#: Modules that add a system's commands: each defines ``add_commands(sub)``, which adds its
#: parsers to the top-level subparsers and sets ``handler=<function(args) -> exit status>``
#: on each leaf parser with ``set_defaults``. Errors they raise are handled as everywhere else.
SYSTEM_COMMAND_MODULES: tuple[str, ...] = (
    "focalnav.cli.odometry",
    "focalnav.cli.laser",
    "focalnav.cli.stereo",
    "focalnav.cli.export",
    "focalnav.cli.vofail",
    "focalnav.cli.inspect",
)


def _default_run_dir() -> Path:
    return Path("runs") / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")


def _build_parser() -> argparse.ArgumentParser:
    from focalnav.cli.parser import Parser

    parser = Parser(
        prog="focalnav",
        description="Lightweight vision-based robot navigation: reproduce the papers' experiments"
                    " and run on-sensor kernels on your own images.")
    parser.add_argument("--version", action="version", version=f"focalnav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    sub.add_parser("list", help="list the registered experiments")

    rep = sub.add_parser("reproduce", help="run the experiments and write a run folder",
                         description="Run the registered experiments (quick profile by default)"
                                     " and write results.sqlite, figures, log.txt and"
                                     " report.html into a new run folder.")
    prof = rep.add_mutually_exclusive_group()
    prof.add_argument("--quick", dest="profile", action="store_const", const="quick",
                      help="laptop scale, a smoke test (default): every experiment took 5 min 0 s"
                           " in one worker on an idle 2-core machine (longer when it is busy)")
    prof.add_argument("--full", dest="profile", action="store_const", const="full",
                      help="the results' scale: the paper's where it fits one machine, otherwise"
                           " the size each docs/<system>.md states (hours)")
    rep.set_defaults(profile=None)
    rep.add_argument("--only", nargs="+", metavar="ID", action="extend",
                     help="run only these experiment ids")
    where = rep.add_mutually_exclusive_group()
    where.add_argument("--out", type=Path, metavar="DIR",
                       help="run folder (default: runs/<UTC timestamp>); must not hold results")
    where.add_argument("--resume", type=Path, metavar="RUN_DIR",
                       help="continue an interrupted run: skip the trials stored there, run the rest")
    rep.add_argument("--cache", type=Path, metavar="DIR",
                     help="keep collected data sets and trained networks in DIR and reuse them"
                          " (sets FOCALNAV_CACHE_DIR)")
    rep.add_argument("--backend", choices=("local", "ray"), default="local",
                     help="where trials run: local processes (default) or a Ray cluster"
                          ' (pip install "focalnav[ray]")')
    rep.add_argument("--workers", type=int, default=None, metavar="N",
                     help="local: worker processes (default 1: in this process);"
                          " ray: CPUs of a local Ray instance; 1 to 4 x this machine's CPUs")
    rep.add_argument("--address", metavar="ADDR",
                     help="Ray cluster to join (host:port, ray://host:port or auto); ray only")
    rep.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    rep.add_argument("--strict", action="store_true",
                     help="treat skipped trials (a missing extra such as torch, or missing data)"
                          " as an error: exit 1 (by default the run exits 0 and lists them)")

    rpt = sub.add_parser("report", help="rebuild report.html of a run folder from its store")
    rpt.add_argument("run_dir", type=Path, metavar="RUN_DIR")

    ppa = sub.add_parser("ppa", help="pixel-processor-array kernels on your own images")
    ppa_sub = ppa.add_subparsers(dest="ppa_command", metavar="PPA_COMMAND", required=True)
    ppa_sub.add_parser("kernels", help="list the kernels and their parameters")
    from focalnav.cli.ppa import add_sdk_commands

    add_sdk_commands(ppa_sub)  # run-kernel, export: SCAMP-5d SDK kernel code in and out
    run = ppa_sub.add_parser(
        "run", help="run a kernel on PNG/JPEG/NPY images",
        description="Run a kernel on images (one per input for 1-frame kernels, consecutive"
                    " pairs for 2-frame kernels); writes <stem>.npz per input and summary.json.")
    run.add_argument("kernel", metavar="KERNEL")
    run.add_argument("images", nargs="+", type=Path, metavar="IMAGE",
                     help="image files, folders, or recordings: video:clip.mp4, bag:run.bag:/camera,"
                          " kitti:DIR:00, ... (docs/data.md)")
    run.add_argument("--out", type=Path, metavar="DIR",
                     help="output folder (default: runs/ppa-<KERNEL>-<UTC timestamp>)")
    run.add_argument("--noise", type=int, default=0, metavar="LEVEL",
                     help="PPA error level 0-3 (default 0: none)")
    run.add_argument("--seed", type=int, default=0, metavar="N", help="seed (default 0)")
    run.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                     help="kernel parameter (repeatable); see 'focalnav ppa kernels'")

    prox = sub.add_parser("proximity", help="the proximity system: on-sensor features, latency")
    prox_sub = prox.add_subparsers(dest="proximity_command", metavar="PROXIMITY_COMMAND", required=True)
    lat = prox_sub.add_parser("latency", help="per-stage chip time of the 40-feature pipeline vs the paper's Table I")
    lat.add_argument("--frames", type=int, default=10, metavar="N",
                     help=f"rendered frames to average over, 2 to {MAX_LATENCY_FRAMES} (default 10)")
    lat.add_argument("--scenario", default="proximity-train-room-a-v1", metavar="ID",
                     help="world scenario that renders the frames")
    lat.add_argument("--noise", type=int, default=0, metavar="LEVEL", help="PPA error level 0-3")
    feats = prox_sub.add_parser("features", help="40 features per frame of your own image sequence",
                                description="Run the on-sensor feature pipeline on an ordered list of"
                                            " images (or a folder); writes a (T, 40) float32 .npy and"
                                            " <stem>.egomotion.npy (T, 2).")
    feats.add_argument("frames", nargs="+", type=Path, metavar="FRAMES",
                       help="image files, a folder, or a recording: video:clip.mp4, bag:run.bag:/camera,"
                            " kitti:DIR:00, ... (docs/data.md)")
    feats.add_argument("--out", type=Path, required=True, metavar="FILE.npy")
    feats.add_argument("--noise", type=int, default=0, metavar="LEVEL", help="PPA error level 0-3")
    feats.add_argument("--seed", type=int, default=0, metavar="N")
    feats.add_argument("--baseline", action="store_true", help="the conventional OpenCV version instead of the PPA")
    est = prox_sub.add_parser("estimate", help="left/centre/right distance estimates per frame of your own images",
                              description="Run a trained proximity network set (one network, or an ensemble, per IR"
                                          " sensor) on an ordered list of images (or a folder): one line per"
                                          " frame with the left, centre and right estimates (m). Default: the"
                                          " networks shipped with the package (networks-v3.json: the ensemble"
                                          " of proximity-approach-v3's full profile, chip set-up v2);"
                                          " --model FILE runs another network file"
                                          " (focalnav.systems.proximity.networks).")
    est.add_argument("frames", nargs="+", type=Path, metavar="FRAMES")
    est.add_argument("--model", type=Path, metavar="FILE",
                     help="network set (.json) to use (default: the shipped networks-v3.json)")
    est.add_argument("--json", action="store_true", help="print JSON instead of a table")
    est.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the chip's noise (default 0)")

    world = sub.add_parser("world", help="the simulated world: scenarios and previews")
    world_sub = world.add_subparsers(dest="world_command", metavar="WORLD_COMMAND", required=True)
    world_sub.add_parser("scenarios", help="list the scenarios")
    wr = world_sub.add_parser(
        "render", help="render frames of a scenario and a contact sheet",
        description="Drive a scenario's route and render its cameras: PNG frames and a"
                    " contact-sheet PNG, so a person can look at it.")
    wr.add_argument("scenario", metavar="SCENARIO")
    wr.add_argument("--frames", type=int, default=8, metavar="N",
                    help=f"frames per camera, 1 to {MAX_RENDER_FRAMES} (default 8)")
    wr.add_argument("--out", type=Path, metavar="DIR",
                    help="output folder (default: runs/world-<SCENARIO>-<UTC timestamp>)")
    wr.add_argument("--seed", type=int, default=0, metavar="N", help="scene seed (default 0)")
    rec = world_sub.add_parser(
        "record", help="drive a scenario and write the episode (NPZ) that 'focalnav export' reads",
        description="Drive a scenario's scripted route with its vehicle and noisy sensors, render its"
                    " cameras, and write the episode as NPZ (docs/ecosystem.md). Rendering costs"
                    " about 1-6 s per simulated second for the ground vehicles and 10-14 s for the"
                    " multirotor's 200 Hz downward camera on one core; --no-frames takes a"
                    " fraction of that.")
    rec.add_argument("scenario", metavar="SCENARIO")
    rec.add_argument("--out", type=Path, required=True, metavar="EPISODE.npz")
    rec.add_argument("--seed", type=int, default=0, metavar="N", help="scene and noise seed (default 0)")
    rec.add_argument("--duration", type=float, metavar="S",
                     help="simulated seconds (default: the scenario's duration; at most 600)")
    rec.add_argument("--no-frames", action="store_true", help="poses, sensors and truth only: no camera frames")
    import importlib

    for module in SYSTEM_COMMAND_MODULES:
        importlib.import_module(module).add_commands(sub)
    add_overwrite_options(parser)
    return parser


def _cmd_list(args: argparse.Namespace) -> int:
    from focalnav.experiments.registry import all_experiments

    exps = all_experiments()
    if not exps:
        print("no experiments are registered")
        return EXIT_OK
    width = max(len(e.id) for e in exps)
    for exp in exps:
        print(f"{exp.id:<{width}}  {exp.title}")
    return EXIT_OK


def _cmd_reproduce(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from focalnav.experiments.runner import reproduce
    from focalnav.report.html import write_report

    resume = args.resume is not None
    out = args.resume if resume else (args.out if args.out is not None else _default_run_dir())
    if args.cache is not None:
        import os

        from focalnav.core.cache import CACHE_ENV

        args.cache.mkdir(parents=True, exist_ok=True)
        os.environ[CACHE_ENV] = str(args.cache.resolve())

    show = _ProgressPrinter(sys.stderr)

    command = "focalnav " + " ".join(shlex.quote(a) for a in argv)
    try:
        summary = reproduce(out, profile=args.profile, only=args.only,
                            progress=None if args.quiet else show, report_writer=write_report,
                            command=command, resume=resume, backend=args.backend,
                            workers=args.workers, address=args.address,
                            overwrite=args.overwrite)
    except KeyboardInterrupt as exc:
        why = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"focalnav: {why}; finished trials are kept in {out}"
              f" (continue with: focalnav reproduce --resume {shlex.quote(str(out))})",
              file=sys.stderr)
        return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED
    stored = f" ({summary.n_skipped} already stored)" if summary.n_skipped else ""
    print(f"{summary.n_trials} trials of {len(summary.experiment_ids)} experiments in"
          f" {summary.elapsed_s:.1f} s; {summary.n_failed} failed, {len(summary.skips)} skipped"
          f"{stored}")
    for line in summary.failures:
        print(f"failed: {line}", file=sys.stderr)
    for line in summary.figure_errors:
        print(f"figure failed: {line}", file=sys.stderr)
    for line in summary.worker_deaths:
        print(f"worker died: {line}", file=sys.stderr)
    for line in summary.skips:
        print(f"skipped: {line}", file=sys.stderr)
    print(f"report: {summary.report_path}")
    if not summary.ok:
        return EXIT_FAILED
    if summary.skips and args.strict:
        print(f"focalnav: {len(summary.skips)} trials skipped and --strict is given",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


class _ProgressPrinter:
    """Prints runner progress: on a terminal one live line (rewritten in place) per
    experiment, kept when the experiment ends or a trial fails or is skipped; elsewhere (a
    pipe, a log file) one plain line per event."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.live = bool(getattr(stream, "isatty", lambda: False)())
        self._open = False  # a live line is on screen without its newline

    def __call__(self, event) -> None:
        line = event.format()
        if not self.live:
            print(line, file=self.stream, flush=True)
            return
        import shutil

        width = shutil.get_terminal_size((100, 20)).columns - 1
        keep = event.status in ("failed", "skipped", "figures") or (
            event.status in ("ok", "stored") and event.trial_index == event.n_trials)
        self.stream.write("\r" + line[:width].ljust(width if self._open else 0))
        self._open = not keep
        if keep:
            self.stream.write("\n")
        self.stream.flush()


def _cmd_report(args: argparse.Namespace) -> int:
    from focalnav.report.html import write_report

    print(write_report(args.run_dir))
    return EXIT_OK


def _cmd_ppa_kernels(args: argparse.Namespace) -> int:
    from focalnav.experiments.ppa.files import kernel_specs

    for spec in kernel_specs():
        frames = "1 frame" if spec.n_frames == 1 else f"{spec.n_frames} frames"
        print(f"{spec.name} ({frames}): {spec.summary}")
        for name, default, doc in spec.parameters():
            print(f"    --param {name}=VALUE  (default {default!r})  {doc}")
    return EXIT_OK


def _cmd_ppa_run(args: argparse.Namespace) -> int:
    from focalnav.experiments.ppa.files import parse_params, run_kernel_on_files

    params = parse_params(args.param)
    out = args.out
    if out is None:
        out = Path("runs") / f"ppa-{args.kernel}-{datetime.now(UTC):%Y%m%dT%H%M%SZ}"
    written = run_kernel_on_files(args.kernel, args.images, out, noise_level=args.noise,
                                  seed=args.seed, params=params, overwrite=args.overwrite)
    for path in written:
        print(path)
    return EXIT_OK


def _cmd_proximity_latency(args: argparse.Namespace) -> int:
    from focalnav.systems.proximity.features import (
        format_latency_table,
        latency_table,
        scenario_frames,
    )

    if not 2 <= args.frames <= MAX_LATENCY_FRAMES:
        raise FocalnavError(f"--frames must be at least 2 (the first frame has no previous one)"
                            f" and at most {MAX_LATENCY_FRAMES}, got {args.frames}")
    if args.noise not in (0, 1, 2, 3):
        raise FocalnavError(f"--noise must be 0, 1, 2 or 3, got {args.noise}")
    frames = scenario_frames(args.scenario, args.frames)
    print(format_latency_table(latency_table(frames, error=args.noise)))
    return EXIT_OK


def _cmd_proximity_features(args: argparse.Namespace) -> int:
    from focalnav.systems.proximity.files import features_from_files

    if args.noise not in (0, 1, 2, 3):
        raise FocalnavError(f"--noise must be 0, 1, 2 or 3, got {args.noise}")
    out = features_from_files(args.frames, args.out, error=args.noise, seed=args.seed,
                              baseline=args.baseline, overwrite=args.overwrite)
    print(out)
    return EXIT_OK


def _cmd_proximity_estimate(args: argparse.Namespace) -> int:
    import json

    from focalnav.systems.proximity.networks import default_network_set_path, estimate_from_files

    model = args.model
    if model is None:
        model = default_network_set_path()
        if not model.is_file():
            raise FocalnavError(f"the shipped proximity networks are missing ({model}); pass --model FILE "
                                "(docs/proximity.md says how to produce them)")
    est = estimate_from_files(args.frames, model, seed=args.seed)
    if args.json:
        print(json.dumps([{"frame": f, "left_m": float(d[0]), "centre_m": float(d[1]), "right_m": float(d[2])}
                          for f, d in zip(est.files, est.distances, strict=True)], indent=1))
    else:
        print(f"{'frame':40s} {'left m':>7s} {'centre m':>8s} {'right m':>7s}")
        for f, d in zip(est.files, est.distances, strict=True):
            print(f"{f:40s} {d[0]:7.3f} {d[1]:8.3f} {d[2]:7.3f}")
    return EXIT_OK


def _cmd_world_scenarios(args: argparse.Namespace) -> int:
    from focalnav.world.scenarios import list_scenarios

    for s in list_scenarios():
        print(f"{s.id:28s} {s.vehicle:14s} {s.title}")
    return EXIT_OK


def _cmd_world_render(args: argparse.Namespace) -> int:
    from focalnav.world.preview import render_preview

    out = args.out
    if out is None:
        out = Path("runs") / f"world-{args.scenario}-{datetime.now(UTC):%Y%m%dT%H%M%SZ}"
    result = render_preview(args.scenario, out, frames=args.frames, seed=args.seed,
                            overwrite=args.overwrite)
    print(f"{len(result.frame_paths)} frames in {result.out_dir}")
    print(f"frame folders (one per view): {', '.join(str(d) for d in result.frame_dirs)}")
    print(f"contact sheet: {result.contact_sheet}")
    return EXIT_OK


def _cmd_world_record(args: argparse.Namespace) -> int:
    from focalnav.world.record import record_episode

    r = record_episode(args.scenario, args.out, seed=args.seed, duration_s=args.duration,
                       frames=not args.no_frames, overwrite=args.overwrite)
    views = ", ".join(r.cameras) or "none"
    print(f"{r.path}: {r.scenario} seed {r.seed}, {r.steps} steps over {r.duration_s:.2f} s"
          f"{' (ended by a collision)' if r.collided else ''}; frames {r.n_frames} per view ({views});"
          f" sensors {', '.join(r.sensors) or 'none'}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``focalnav`` command line with ``argv`` (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 success, 1 some trials failed, 2 error (one line on stderr),
        130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _build_parser()
    args = parser.parse_args(argv)
    import signal
    import threading

    previous_term = None
    if threading.current_thread() is threading.main_thread():
        previous_term = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        return _dispatch(parser, args, argv)
    finally:
        if previous_term is not None:
            signal.signal(signal.SIGTERM, previous_term)


def _dispatch(parser: argparse.ArgumentParser, args: argparse.Namespace,
              argv: Sequence[str]) -> int:
    try:
        handler = getattr(args, "handler", None)
        if handler is not None:
            return int(handler(args))
        if args.command == "list":
            return _cmd_list(args)
        if args.command == "reproduce":
            return _cmd_reproduce(args, argv)
        if args.command == "report":
            return _cmd_report(args)
        if args.command == "ppa":
            if args.ppa_command == "kernels":
                return _cmd_ppa_kernels(args)
            return _cmd_ppa_run(args)
        if args.command == "proximity":
            if args.proximity_command == "latency":
                return _cmd_proximity_latency(args)
            if args.proximity_command == "estimate":
                return _cmd_proximity_estimate(args)
            return _cmd_proximity_features(args)
        if args.command == "world":
            if args.world_command == "scenarios":
                return _cmd_world_scenarios(args)
            if args.world_command == "record":
                return _cmd_world_record(args)
            return _cmd_world_render(args)
    except (FocalnavError, OSError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"focalnav: error: {message}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        if isinstance(exc, Terminated):
            print("focalnav: terminated", file=sys.stderr)
            return EXIT_TERMINATED
        print("focalnav: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    return EXIT_ERROR  # pragma: no cover
