"""``redundant-mbd replay RESULT``: the result (or its program), or a job folder's whole program, in
meshcat, live or as a page."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..exceptions import RedundantMBDError
from ..files import write_text_atomic
from .common import EXIT_OK, load_result
from .program import build_from_args


def run(args: argparse.Namespace) -> int:
    import time

    from .._network import is_loopback
    from ..trajectory import Trajectory
    from ..viz.meshcat_replay import build_replay, static_html
    from ..viz.server import LOOPBACK, MeshcatServer

    if args.html is not None and args.host is not None:
        raise RedundantMBDError("--host applies to a live replay, not to --html (no server stays)")
    host = LOOPBACK if args.host is None else args.host
    if args.result.is_dir():  # a job folder: its whole program
        from ..job import load_program
        from ..scene import Scene

        if args.program or args.scene is not None:
            raise RedundantMBDError(
                f"{args.result}: a job folder is a program with its own scene: drop --program "
                "and --scene"
            )
        motion: Any = load_program(args.result)
        scene = Scene.load(Path(json.loads((args.result / "job.json").read_text())["scene"]))
    else:
        doc, scene = load_result(args)
        trajectory = Trajectory.from_result(doc)
        motion = build_from_args(args, doc, scene) if args.program else trajectory
    with MeshcatServer.start(host) as server:
        replay = build_replay(
            scene.problem,
            motion,
            server.visualizer(),
            tube=args.tube,
            colours=args.colours,
            frame=args.frame,
        )
        if args.html is not None:
            write_text_atomic(static_html(replay), args.html)
            print(f"wrote {args.html} ({_replayed(motion)}, open it in a browser)")
            return EXIT_OK
        if not is_loopback(host):
            print(
                f"redundant-mbd: warning: the replay listens on {host}, port {server.port}: "
                "anyone who can reach this machine there can open it",
                file=sys.stderr,
            )
        if server.port_moved:
            print(f"port {server.requested_port} is in use: serving on {server.port}")
        try:  # from the moment the URL is out, Ctrl-C is the way to stop: exit 0
            print(
                f"meshcat replay at {server.web_url} ({_replayed(motion)}, server "
                f"pid {server.pid}); Ctrl-C to stop",
                flush=True,
            )
            if args.hold is not None:
                time.sleep(args.hold)
            else:
                while True:
                    time.sleep(3600)
        except KeyboardInterrupt:
            pass
    return EXIT_OK


def _replayed(motion: Any) -> str:
    """What a replay shows, for its one-line message."""
    if hasattr(motion, "tool_intervals"):
        return (
            f"job, cycle {motion.cycle_time:.3f} s, {len(motion.tool_intervals())} strokes, tool "
            f"on for {motion.tool_on_time:.3f} s"
        )
    if hasattr(motion, "cycle_time"):
        return (
            f"program, cycle {motion.cycle_time:.3f} s, tool on for {motion.process_duration:.3f} s"
        )
    return f"t_f {motion.duration:.3f} s"
