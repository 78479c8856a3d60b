"""``robust-mpc replay``: show a recorded motion in Meshcat (live) or export standalone HTML."""

from __future__ import annotations

import argparse

HELP = "replay a recorded motion (.npz) in Meshcat, live or as a standalone HTML file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", nargs="?", help="motion file written by Motion.save (.npz)")
    parser.add_argument(
        "--demo", action="store_true", help="replay the built-in short COMAN walk instead of a file"
    )
    parser.add_argument(
        "--html",
        metavar="OUT.html",
        help="write a standalone HTML replay (plays from file://, no network)",
    )
    parser.add_argument("--save", metavar="OUT.npz", help="also save the (demo) motion")
    parser.add_argument("--fps", type=float, default=50.0, help="animation key frames per s")
    parser.add_argument("--no-push", action="store_true", help="demo without the projectile")
    parser.add_argument(
        "--fixed-camera",
        action="store_true",
        help="a fixed camera instead of one following the robot",
    )
    parser.add_argument(
        "--no-wait",
        action="store_true",
        help="live: load the scene and return instead of serving until Ctrl-C",
    )
    parser.add_argument(
        "--stream",
        action="store_true",
        help="live: push the poses from Python at real time (no animation)",
    )


def check_arguments(args: argparse.Namespace):
    """Check the arguments before any slow set-up; returns the motion read from FILE (or
    ``None`` with ``--demo``).

    Raises
    ------
    ProblemDefinitionError
        FILE and ``--demo`` both or neither given, FILE not a motion file, an output path
        that cannot be written, ``--fps`` not > 0, a live-only option with ``--html``.
    """
    import math

    from ..exceptions import ProblemDefinitionError
    from ..kinematics.motion import Motion
    from . import check_output_file

    if args.demo == bool(args.file):
        raise ProblemDefinitionError(
            f"replay needs either FILE or --demo (got file={args.file!r}, demo={args.demo})"
        )
    if args.no_push and not args.demo:
        raise ProblemDefinitionError("--no-push applies to --demo only")
    if not (math.isfinite(args.fps) and args.fps > 0):
        raise ProblemDefinitionError(f"--fps must be > 0 (got {args.fps})")
    if args.html and (args.stream or args.no_wait):
        raise ProblemDefinitionError("--stream and --no-wait are for the live viewer, not --html")
    if args.html:
        check_output_file(args.html, option="--html")
    if args.save:
        check_output_file(args.save, option="--save")
    return None if args.demo else Motion.load(args.file)


def run(args: argparse.Namespace) -> int:
    motion = check_arguments(args)

    from ..robots import load
    from ..viz.replay import LiveReplay, export_html
    from ..viz.scene import SceneOptions

    if motion is None:
        from ..robots.coman.demo import demo_motion

        robot = load("coman")
        motion, traj = demo_motion(robot=robot, push=not args.no_push)
        print(
            f"demo: {len(traj.times)} IK ticks, worst COM error "
            f"{1e3 * traj.worst_com_error:.4f} mm, worst foot error "
            f"{1e3 * traj.worst_foot_error:.4f} mm, "
            f"{1e3 * traj.mean_tick_seconds:.2f} ms per tick"
        )
    else:
        robot = load(motion.robot)
    options = SceneOptions(fps=args.fps, camera_follow=not args.fixed_camera)
    if args.html:
        path = export_html(motion, robot.model, robot.visual_model, args.html, options=options)
        print(f"HTML replay written to {path} ({path.stat().st_size / 1e6:.1f} MB)")
        return 0
    live = LiveReplay(
        motion, robot.model, robot.visual_model, options=options, animate=not args.stream
    )
    print(f"Meshcat viewer: {live.url}  (panel: Animations > play / pause / time)")
    try:
        if args.stream:
            live.stream()
        elif not args.no_wait:
            print("serving; Ctrl-C to stop")
            live.wait()
    finally:
        live.close()
    return 0
