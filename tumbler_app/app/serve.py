"""`tumbler serve`: drive the simulated Go1 from a browser.

    tumbler serve                         # http://127.0.0.1:8080, checkpoints/, hind legs, plane
    tumbler serve --host 0.0.0.0          # reachable from other machines (only when asked)
    tumbler serve --rerun serve           # also stream to a Rerun viewer on 127.0.0.1:9876

Every problem a user can fix (missing or broken checkpoint, port in use, unwritable .rrd path)
ends with one message saying what to do and exit status 2.  SIGTERM and Ctrl-C stop it cleanly
(exit status 0, the .rrd complete); the .rrd is flushed at least once a second, so even a SIGKILL
leaves a readable file missing less than the last second."""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from ..robot.terrain import TERRAINS
from ..sim.modes import MODE_NAMES as MODES
from .pacing import SPEEDS
from .preflight import PreflightError, check_port_free, check_writable_file

EXIT_USAGE = 2
log = logging.getLogger("tumbler.serve")


def add_serve_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1",
                        help="interface to listen on (default 127.0.0.1; 0.0.0.0 for all interfaces)")
    parser.add_argument("--port", type=int, default=8080, help="HTTP/websocket port (default 8080)")
    parser.add_argument("--checkpoints", type=Path, default=Path("checkpoints"),
                        help="folder with <mode>.pt and <mode>.json model cards (default checkpoints/)")
    parser.add_argument("--mode", choices=MODES, default="hind", help="mode to start in (default hind)")
    parser.add_argument("--terrain", choices=TERRAINS, default="plane", help="ground to start on (default plane)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help=f"pacing, x real time: one of {', '.join(f'{s:g}' for s in SPEEDS)} (default 1; "
                             f"the physics keeps its 5 ms steps, only the wall clock changes)")
    parser.add_argument("--rerun", choices=("file", "serve", "off"), default="file",
                        help="file: log every control step to --rrd; serve: the file plus a live gRPC stream "
                             "on 127.0.0.1:--rerun-port for a Rerun viewer; off: no logging (default file)")
    parser.add_argument("--rrd", type=Path, default=Path("runs/serve.rrd"), help="Rerun file (default runs/serve.rrd)")
    parser.add_argument("--rerun-port", type=int, default=9876, help="gRPC port for --rerun serve (default 9876)")
    parser.add_argument("--rrd-max-mb", type=float, default=1000.0,
                        help="stop Rerun logging when the .rrd reaches this size (default 1000 MB)")
    parser.add_argument("--compare", type=Path, default=None, metavar="PATH",
                        help="side by side: a second robot 1 m to the right driven by this checkpoint (of the "
                             "--mode policy's mode, e.g. checkpoints/ablation-350/vanilla_s1.pt), with the same "
                             "commands and pushes")
    parser.add_argument("--max-seconds", type=float, default=None,
                        help="stop after this many seconds of wall-clock time (tests, screenshots)")


def _fail(message: str) -> int:
    print(f"tumbler serve: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def _load_checkpoints(directory: Path, mode: str):
    from .policies import how_to_get, load_all

    if not directory.is_dir():
        raise PreflightError(f"checkpoint folder {directory} does not exist, so there is no "
                             f"{directory / (mode + '.pt')}. {how_to_get(mode, directory / (mode + '.pt'))}")
    entries = load_all(directory)
    if not entries[mode].available:
        raise PreflightError(entries[mode].problem)
    for other, entry in entries.items():
        if not entry.available:
            log.warning("mode %s disabled: %s", other, entry.problem)
        else:
            log.info("mode %s: %s (%s)", other, entry.path, entry.verdict())
    return entries


def _load_compare(path: Path, mode: str):
    from .compare import CompareError, check_compare
    from .policies import load_file

    if not path.is_file():
        raise PreflightError(f"--compare {path}: no such file")
    entry = load_file(mode, path)
    if entry.problem and "holds a" in entry.problem:
        raise PreflightError(f"--compare {path}: {entry.problem}; the robot beside it starts in '{mode}' "
                             f"(pick a {mode} checkpoint, or another --mode)")
    try:
        check_compare(entry, mode)
    except CompareError as exc:
        raise PreflightError(str(exc)) from None
    return entry


def run_serve(args: argparse.Namespace) -> int:
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        if args.port != 0:
            check_port_free(args.host, args.port, "the web UI")
        if args.rerun != "off":
            check_writable_file(args.rrd, "the Rerun recording")
        if args.rerun == "serve":
            check_port_free("127.0.0.1", args.rerun_port, "the Rerun gRPC server")
        if args.speed not in SPEEDS:
            raise PreflightError(f"--speed {args.speed:g} is not offered; choose from "
                                 f"{', '.join(f'{s:g}' for s in SPEEDS)}")
        if not args.rrd_max_mb > 0:
            raise PreflightError(f"--rrd-max-mb must be positive, got {args.rrd_max_mb}")
        if args.max_seconds is not None and not args.max_seconds > 0:
            raise PreflightError(f"--max-seconds must be positive, got {args.max_seconds}")
        checkpoints = _load_checkpoints(args.checkpoints, args.mode)
        compare = _load_compare(args.compare, args.mode) if args.compare is not None else None
    except PreflightError as exc:
        return _fail(str(exc))

    import mujoco
    import torch

    from .app import PortInUse, TumblerApp   # viser, mujoco: only once the input is known good
    from .rerun_log import RerunLogger

    # One policy call per 20 ms on a batch of one: extra intra-op threads only fight the
    # physics, the web server and (often) a training run for the same cores.
    torch.set_num_threads(1)
    # MuJoCo's warnings (an unstable state, which the app resets) go to the server log rather
    # than to a MUJOCO_LOG.TXT in the working directory.
    mujoco.set_mju_user_warning(lambda message: log.warning("MuJoCo: %s", message.strip()))

    try:
        rerun = RerunLogger(args.rerun, args.rrd, grpc_port=args.rerun_port, max_mb=args.rrd_max_mb)
    except Exception as exc:  # noqa: BLE001 - rerun reports sink problems as assorted errors
        return _fail(f"cannot start Rerun logging ({args.rerun}, {args.rrd}): {exc}")
    try:
        app = TumblerApp(checkpoints, args.mode, args.terrain, host=args.host, port=args.port, rerun=rerun,
                         compare=compare)
    except PortInUse as exc:
        rerun.close()
        return _fail(f"{exc}; choose another --port")
    app.set_speed(args.speed)
    app.panel.speed.value = f"{args.speed:g}x"
    previous = _stop_on_signals(app) if threading.current_thread() is threading.main_thread() else {}
    _announce(app, args, rerun)
    try:
        app.run(max_seconds=args.max_seconds)
    except KeyboardInterrupt:
        print("stopping", file=sys.stderr)
    finally:
        app.close()
        for signum, handler in previous.items():    # run_serve called in-process (tests) leaves them as found
            signal.signal(signum, handler)
    return 0


def _stop_on_signals(app) -> dict:
    """SIGTERM (`docker stop`) and Ctrl-C end the loop between two ticks, so nothing is cut off
    mid-step and the .rrd gets closed; a second Ctrl-C while shutting down interrupts as usual."""
    def stop(signum, _frame) -> None:
        print(f"stopping ({signal.Signals(signum).name})", file=sys.stderr, flush=True)
        if signum == signal.SIGINT:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        app.stop()

    return {signum: signal.signal(signum, stop) for signum in (signal.SIGTERM, signal.SIGINT)}


def _is_loopback(host: str) -> bool:
    import ipaddress
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False     # a host name: it may resolve to anything


def _announce(app, args, rerun) -> None:
    print(f"TumblerNet teleop: open {app.url} in a browser", flush=True)
    if not _is_loopback(args.host):
        where = "all interfaces" if args.host in ("0.0.0.0", "::") else args.host
        print(f"  WARNING: listening on {where}, port {app.server.get_port()}: anyone who can reach this port "
              f"can drive the robot (there is no login); use --host 127.0.0.1 to keep it to this machine",
              file=sys.stderr, flush=True)
    if rerun.enabled:
        print(f"  Rerun recording: {rerun.rrd_path}", flush=True)
    if rerun.viewer_url:
        print(f"  Rerun live stream: `rerun {rerun.viewer_url}` opens a viewer on it", flush=True)
