"""``robust-mpc walk``: COMAN walking in MuJoCo with step adaptation and the paper's push."""

from __future__ import annotations

import argparse

HELP = "COMAN walks in MuJoCo physics (online step adaptation, push recovery, Fig. 13)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        default="walk-out",
        metavar="DIR",
        help="output folder (metrics.json, fig13.png, plots, replay.html)",
    )
    parser.add_argument("--robot", default="coman", help="robot (only coman has physics)")
    parser.add_argument("--steps", type=int, default=16, help="advancing steps of the plan")
    parser.add_argument("--step-length", type=float, default=0.25, help="[m]")
    parser.add_argument("--step-cycle", type=float, default=0.6, help="[s]")
    parser.add_argument("--step-width", type=float, default=None, help="[m] (default: hips)")
    parser.add_argument(
        "--controller",
        default="robust-epsac",
        choices=("robust-epsac", "epsac", "preview"),
        help="gait generator",
    )
    parser.add_argument(
        "--epsac-base",
        default="preview",
        choices=("preview", "shifted", "hold"),
        help="EPSAC base input sequence",
    )
    parser.add_argument("--no-adaptation", action="store_true", help="fixed footsteps")
    parser.add_argument(
        "--no-torque-feedforward",
        action="store_true",
        help="servos without the inverse-dynamics torque feed-forward",
    )
    parser.add_argument(
        "--no-sole-correction",
        action="store_true",
        help="no compensation of the IK's horizontal sole residual",
    )
    parser.add_argument("--push", default="projectile", choices=("projectile", "impulse", "none"))
    parser.add_argument("--push-time", type=float, default=5.5, help="arrival time [s]")
    parser.add_argument(
        "--push-height",
        type=float,
        default=None,
        help="height of the hit [m] (default: middle of the torso)",
    )
    parser.add_argument("--push-speed", type=float, default=11.0, help="projectile [m/s]")
    parser.add_argument("--push-mass", type=float, default=0.5, help="projectile [kg]")
    parser.add_argument("--push-impulse", type=float, default=5.5, help="impulse mode [N s]")
    parser.add_argument(
        "--push-direction",
        type=float,
        nargs=2,
        default=(1.0, 0.0),
        metavar=("DX", "DY"),
        help="horizontal push direction (+x: from behind)",
    )
    parser.add_argument("--duration", type=float, default=None, help="[s] (default: the plan)")
    parser.add_argument("--no-html", action="store_true", help="skip replay.html")
    parser.add_argument(
        "--view",
        action="store_true",
        help="watch live in Meshcat (streams the physics while it runs)",
    )


def scenario_from_args(args: argparse.Namespace):
    from ..problems.coman_walk import WalkScenario

    return WalkScenario(
        robot=args.robot,
        n_steps=args.steps,
        step_length=args.step_length,
        step_cycle=args.step_cycle,
        step_width=args.step_width,
        controller=args.controller,
        epsac_base=args.epsac_base,
        adaptation=not args.no_adaptation,
        push=args.push,
        torque_feedforward=not args.no_torque_feedforward,
        sole_correction=0.0 if args.no_sole_correction else 1.0,
        push_time=args.push_time,
        push_height=args.push_height,
        push_speed=args.push_speed,
        push_mass=args.push_mass,
        push_impulse=args.push_impulse,
        push_direction=tuple(args.push_direction),
        duration=args.duration,
    )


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
    from pathlib import Path

    from ..problems import coman_walk

    sc = scenario_from_args(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = coman_walk.build(sc)
    duration = ctx.plan.duration if sc.duration is None else sc.duration
    bar, progress = _progress_bar(duration)
    on_tick = _live_viewer(ctx, sc.Ts) if args.view else None
    import time as _t

    t0 = _t.perf_counter()
    log = ctx.walker.run(sc.duration, progress=progress, on_tick=on_tick)
    wall = _t.perf_counter() - t0
    bar.close()
    m = coman_walk.metrics(log, ctx, wall)
    write_outputs(out, log, ctx, m, html=not args.no_html)
    status = f"FELL at {log.fall_time:.2f} s ({log.fall_reason})" if log.fallen else "no fall"
    print(
        f"{status}; {m['steps_walked']} steps; simulated {m['simulated_s']:.2f} s in "
        f"{wall:.2f} s (real-time factor {m['real_time_factor']:.2f}); "
        f"step length change max {m['step_length_change_max']:.3f} m; CoP outside the "
        f"support polygon on {m['cop_outside_support_polygon_not_transient']} samples "
        f"outside transients (of {m['cop_samples']}); outputs in {out}"
    )
    return 1 if log.fallen else 0


def _progress_bar(duration: float):
    """A tqdm bar in simulated seconds and the walker's ``progress`` callback."""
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
            bar.update(t - state["last"])
            state["last"] = t

    return bar, progress


def _live_viewer(ctx, Ts: float):
    """A Meshcat viewer streaming the physics (every 8th tick, paced to real time); returns
    the walker's ``on_tick`` callback."""
    import time as _time

    import meshcat
    import meshcat.geometry as mg
    import numpy as np
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    vis = MeshcatVisualizer(ctx.robot.model, ctx.robot.collision_model, ctx.robot.visual_model)
    live = meshcat.Visualizer()
    print(f"Meshcat viewer: {live.url()}")
    vis.initViewer(viewer=live)
    vis.loadViewerModel()
    live["ball"].set_object(mg.Sphere(0.045), mg.MeshLambertMaterial(color=0xF09A1A))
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
        pp = ctx.sim.projectile_position()
        if pp is not None:
            live["ball"].set_transform(pin.SE3(np.eye(3), pp).homogeneous)
        lag = t - (_time.perf_counter() - t_wall["t0"])
        if lag > 0:
            _time.sleep(lag)

    return on_tick


def write_outputs(out, log, ctx, metrics: dict, *, html: bool = True) -> None:
    """``metrics.json``, the figures (fig13, COM/ZMP/footsteps, joint tracking), the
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
    ):
        fig = plot(log)
        fig.savefig(out / name, dpi=dpi)
        plt.close(fig)
    motion = motion_from_log(log, ctx)
    motion.save(out / "motion.npz")
    if html:
        from ..viz.replay import export_html

        export_html(motion, ctx.robot.model, ctx.robot.visual_model, out / "replay.html")
