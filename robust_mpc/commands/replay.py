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
        "--no-wait",
        action="store_true",
        help="live: load the scene and return instead of serving until Ctrl-C",
    )
    parser.add_argument(
        "--stream",
        action="store_true",
        help="live: push the poses from Python at real time (no animation)",
    )


def run(args: argparse.Namespace) -> int:
    from ..exceptions import ProblemDefinitionError
    from ..kinematics.motion import Motion
    from ..robots import load
    from ..viz.replay import LiveReplay, export_html
    from ..viz.scene import SceneOptions

    if args.demo == bool(args.file):
        raise ProblemDefinitionError(
            f"replay needs either FILE or --demo (got file={args.file!r}, demo={args.demo})"
        )
    if args.demo:
        from ..robots.coman.demo import demo_motion

        robot = load("coman")
        motion, traj = demo_motion(robot=robot, push=not args.no_push)
        s = traj.summary()
        print(
            f"demo: {s['ticks']} IK ticks, worst COM error {1e3 * s['worst_com_error_m']:.4f}"
            f" mm, worst foot error {1e3 * s['worst_foot_error_m']:.4f} mm, "
            f"{s['mean_tick_ms']:.2f} ms per tick"
        )
    else:
        motion = Motion.load(args.file)
        robot = load(motion.robot)
    if args.save:
        print(f"motion saved to {motion.save(args.save)}")
    options = SceneOptions(fps=args.fps)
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
