"""``robust-mpc walk``: COMAN walking in MuJoCo with step adaptation and the paper's push."""

from __future__ import annotations

import argparse

from ..exceptions import ProblemDefinitionError

HELP = "COMAN walks in MuJoCo physics (online step adaptation, push recovery, Fig. 13)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..walking import spec

    parser.add_argument(
        "--out",
        default="walk-out",
        metavar="DIR",
        help="output folder (metrics.json, fig13.png, plots, replay.html)",
    )
    parser.add_argument(
        "--spec",
        metavar="FILE",
        default=None,
        help="a walk spec TOML file ([gait], [generator], ... tables) under the flags below",
    )
    parser.add_argument(
        "--print-spec",
        action="store_true",
        help="print the walk spec of the given file and flags as TOML and exit",
    )
    parser.add_argument("--no-html", action="store_true", help="skip replay.html")
    parser.add_argument(
        "--view",
        action="store_true",
        help="watch live in Meshcat (streams the physics while it runs)",
    )
    parser.add_argument(
        "--fixed-camera",
        action="store_true",
        help="replay.html and --view: a fixed camera instead of one following the robot",
    )
    spec.add_arguments(parser)


def spec_from_args(args: argparse.Namespace):
    """The :class:`~robust_mpc.walking.spec.WalkSpec` of ``--spec FILE`` and the
    ``--section.key`` flags (validated: a mistake raises a named error), with the defaults
    of the robot it selects in the fields they do not set."""
    from ..problems import coman_walk
    from ..walking.spec import WalkSpec, from_arguments

    base = WalkSpec.from_toml(args.spec) if args.spec else WalkSpec()
    return coman_walk.resolved(from_arguments(args, base))  # with the robot's defaults


def motion_from_log(log, ctx):
    """A :class:`~robust_mpc.kinematics.Motion` of the physics motion (with the projectile)."""
    import numpy as np

    from ..kinematics.motion import ExtraBody, Motion, SupportPolygon

    robot = ctx.robot
    model = robot.model
    jq = np.array([model.joints[model.getJointId(n)].idx_q for n in ctx.physics.joint_names])
    T = len(log.t)
    q = np.tile(np.array(robot.q_nominal), (T, 1))
    q[:, :3] = log.base_pose[:, :3]
    w, x, y, z = (log.base_pose[:, 3 + i] for i in range(4))
    q[:, 3], q[:, 4], q[:, 5], q[:, 6] = x, y, z, w
    q[:, jq] = log.q_measured
    bodies: tuple[ExtraBody, ...] = ()
    if np.isfinite(log.projectile).any():
        r = ctx.physics.projectile.radius if ctx.physics.projectile else 0.045
        bodies = (ExtraBody("projectile", log.projectile, radius=r),)
    polys = []
    plan = ctx.walker.plan
    for ph in plan.phases:
        if ph.t_start < log.t[-1]:
            polys.append(
                SupportPolygon(
                    ph.t_start, ph.t_end, plan.support_polygon(0.5 * (ph.t_start + ph.t_end))
                )
            )
    cop = np.where(np.isfinite(log.cop), log.cop, log.zmp_reference)
    return Motion(
        robot=robot.name,
        times=log.t,
        q=q,
        com=log.com,
        zmp=cop,
        footsteps=log.footsteps,
        footstep_sides=log.footstep_sides,
        support_polygons=tuple(polys),
        bodies=bodies,
        foot_size=(robot.foot_length, robot.foot_width),
        foot_center=robot.foot_center,
    )


def run(args: argparse.Namespace) -> int:

    from ..problems import coman_walk
    from . import check_output_dir

    sc = spec_from_args(args)
    if args.print_spec:
        print(sc.to_toml(), end="")
        return 0
    out = check_output_dir(args.out, option="--out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        msg = f"--out: cannot create folder {str(out)!r} ({e.strerror})"
        raise ProblemDefinitionError(msg) from None
    ctx = coman_walk.build(sc)
    duration = ctx.plan.duration if sc.plant.duration is None else sc.plant.duration
    bar, progress = _progress_bar(duration)
    on_tick = (
        _live_viewer(ctx, sc.generator.Ts, follow=not args.fixed_camera) if args.view else None
    )
    import time as _t

    t0 = _t.perf_counter()
    log = ctx.walker.run(sc.plant.duration, progress=progress, on_tick=on_tick)
    wall = _t.perf_counter() - t0
    bar.close()
    m = coman_walk.metrics(log, ctx, wall)
    write_outputs(out, log, ctx, m, html=not args.no_html, follow=not args.fixed_camera)
    status = f"FELL at {log.fall_time:.2f} s ({log.fall_reason})" if log.fallen else "no fall"
    print(
        f"{status}; {m['steps_walked']} steps; simulated {m['simulated_s']:.2f} s in "
        f"{wall:.2f} s (real-time factor {m['real_time_factor']:.2f}); "
        f"step length change max {m['step_length_change_max']:.3f} m; CoP outside the "
        f"support polygon on {m['cop_outside_support_polygon_not_transient']} samples "
        f"outside transients (of {m['cop_samples']}); outputs in {out}"
    )
    if (sc.gait.command or sc.gait.path) and "final_position_m" in m:
        x, y = m["final_position_m"]
        cx, cy = m["commanded_final_position_m"]
        print(
            f"final pose ({x:.3f}, {y:.3f}) m, {m['final_heading_deg']:.1f} deg; commanded "
            f"({cx:.3f}, {cy:.3f}) m, {m['commanded_final_heading_deg']:.1f} deg; error "
            f"{1e3 * m['final_position_error_m']:.0f} mm, {m['final_heading_error_deg']:.1f} deg"
        )
    return 1 if log.fallen else 0


def _progress_bar(duration: float):
    """A tqdm bar in simulated seconds and the walker's ``progress`` callback (the total
    grows with a walk that lengthens its plan, the touch-down wait or the timing)."""
    from tqdm import tqdm

    bar = tqdm(
        total=round(duration, 3),
        unit="sim s",
        desc="walk",
        leave=True,
        bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]",
    )
    state = {"last": 0.0}

    def progress(t: float) -> None:
        if t - state["last"] >= 0.05:
            if t > bar.total:
                bar.total = t + 1e-9  # never below the count
            bar.update(t - state["last"])
            state["last"] = t

    return bar, progress


def _live_viewer(ctx, Ts: float, *, follow: bool = True):
    """A Meshcat viewer streaming the physics (every 8th tick, paced to real time); returns
    the walker's ``on_tick`` callback."""
    import time as _time

    import meshcat.geometry as mg
    import numpy as np
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    from ..viz.meshcat_server import live_visualizer

    vis = MeshcatVisualizer(ctx.robot.model, ctx.robot.collision_model, ctx.robot.visual_model)
    live = live_visualizer()  # its server stops with this process
    print(f"Meshcat viewer: {live.url()}")
    vis.initViewer(viewer=live)
    vis.loadViewerModel()
    live["ball"].set_object(mg.Sphere(0.045), mg.MeshLambertMaterial(color=0xF09A1A))
    from ..viz.replay import LiveFollow

    camera = LiveFollow(live, ("pinocchio", "ball", "Grid", "Axes")) if follow else None
    model = ctx.robot.model
    jq = [model.joints[model.getJointId(n)].idx_q for n in ctx.physics.joint_names]
    q = ctx.robot.q_nominal.copy()
    t_wall = {"t0": _time.perf_counter()}

    def on_tick(t, _q_ik):
        if round(t / Ts) % 8:
            return
        bp, bq = ctx.sim.base_pose()
        q[:3] = bp
        q[3:7] = [bq[1], bq[2], bq[3], bq[0]]
        q[jq] = ctx.sim.joint_positions()
        vis.display(q)
        if camera is not None:
            camera.update(t, bp[:2])
        pp = ctx.sim.projectile_position()
        if pp is not None:
            live["ball"].set_transform(pin.SE3(np.eye(3), pp).homogeneous)
        lag = t - (_time.perf_counter() - t_wall["t0"])
        if lag > 0:
            _time.sleep(lag)

    return on_tick


def write_outputs(out, log, ctx, metrics: dict, *, html: bool = True, follow: bool = True) -> None:
    """``metrics.json``, the figures (fig13, COM/ZMP/footsteps, joint tracking, DCM), the
    motion (``motion.npz``) and, with ``html``, the replay page in the folder ``out``."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..viz import walk_plots

    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float))
    for name, plot, dpi in (
        ("fig13.png", walk_plots.fig13, 120),
        ("com_zmp_footsteps.png", walk_plots.plot_com_zmp_footsteps, 120),
        ("joint_tracking.png", walk_plots.plot_joint_tracking, 110),
        ("dcm.png", walk_plots.plot_dcm, 110),
    ):
        fig = plot(log)
        fig.savefig(out / name, dpi=dpi)
        plt.close(fig)
    if walk_plots.has_estimate(log):
        fig = walk_plots.plot_estimate(log)
        fig.savefig(out / "estimate.png", dpi=110)
        plt.close(fig)
    motion = motion_from_log(log, ctx)
    motion.save(out / "motion.npz")
    if html:
        from ..viz.replay import export_html
        from ..viz.scene import SceneOptions

        export_html(
            motion,
            ctx.robot.model,
            ctx.robot.visual_model,
            out / "replay.html",
            options=SceneOptions(camera_follow=follow),
        )
