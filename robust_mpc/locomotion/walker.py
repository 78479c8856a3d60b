"""The physics walker: a cart-table gait generator closed on the measured COM, step
adaptation, swing re-planning and whole-body IK, driving a simulator.

One control tick (period ``Ts``, 5 ms) of :class:`Walker` calls the stages of
:mod:`.stages` in order::

    pushes -> measure -> fall check -> feedback -> adapt -> generate -> log -> stabilise
           -> swing (ankle without the stabiliser) -> IK (sole correction)
           -> actuate (torque feed-forward, targets, advance)

"measure" is the state estimate of the robot's sensors (``sensing``,
:class:`~.estimator.Sensing`: IMU, encoders, ankle F/T, contact detection) for every stage,
or the simulator's truth without it; the fall check and the log read the truth.

Everything robot-specific comes in through the objects passed to :class:`Walker`: a
simulator with the :class:`~robust_mpc.physics.interface.WalkingSimulator` interface, a
:class:`~robust_mpc.kinematics.WholeBodyIK`, the map from physics joints to ``q`` indices.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from ..physics.sensors import quaternion_matrix
from ..walking.cart_table import GRAVITY
from ..walking.gait import GaitPlan, Phase
from ..walking.generator import CartTableGenerator, nominal_com_trajectory
from ..walking.spec import AdaptationSpec, AnkleSpec, FeedbackSpec, PostureSpec, StabiliserSpec
from . import stages as st
from .ik import SoleCorrection, sole_targets, solve_ik
from .options import (
    ImpulsePush,
    ProjectilePush,
)
from .posture import PostureCorrection, PostureFeedback
from .recorder import WalkLog, finish_log, new_log, write_tick
from .stabiliser import Stabiliser
from .swing import GroundFinder, SwingReplanner, SwingTilt, base_tilt_error, check_swing_tilt
from .windows import PlanWindows

__all__ = ["Walker"]


class Walker:
    """The closed loop of the module docstring.

    Parameters
    ----------
    simulator : WalkingSimulator (e.g. :class:`~robust_mpc.physics.sim.Simulator`)
    ik : WholeBodyIK
    plan : GaitPlan, the nominal plan (footsteps in the world, starting at ``t = 0``)
    generator : CartTableGenerator
    joint_q_index : (n,) int, index in the IK configuration ``q`` of each simulator joint
    q0 : (nq,) initial IK configuration (both soles on the footsteps 0 and 1)
    com_height : float, constant COM height commanded to the IK [m]
    feedback, adaptation, ankle, stabiliser : sections of the walk spec
        (:class:`~robust_mpc.walking.spec.FeedbackSpec`, ``AdaptationSpec``, ``AnkleSpec``,
        ``StabiliserSpec``; None: no stabiliser, the ankle foot damping)
    pushes : sequence of ProjectilePush / ImpulsePush
    fall_height : float, base height under which the robot counts as fallen [m]
    fall_tilt : float, base tilt over which it counts as fallen [rad]
    sole_bodies : (left, right) simulator body names of the soles (measured poses), or None
    ik_iterations : IK iterations per tick; ``fast_ik`` :func:`~.ik.fast_ik_solve`
    torque_feedforward : :class:`~robust_mpc.kinematics.dynamics.TorqueFeedForward` or
        None; the servos then get the joint torques of the commanded motion (the IK
        configurations) as a feed-forward (a double support is split by the model ZMP)
    sole_correction : float in [0, 1], gain per tick of the compensation of the IK's
        horizontal sole residual (:class:`~.ik.SoleCorrection`; 0 turns it off): the IK is
        a weighted least-squares compromise with its posture task and leaves the soles a
        few millimetres off their targets, which the real robot accumulates into a drift
        of the feet from the plan. The vertical residual (the clearance) is left alone.
    sole_correction_limit : bound of each component of the accumulated correction [m]
    swing_tilt : ``(roll_gain, pitch_gain, deadband, ramp, leak)`` of the swing sole held
        in the world frame against the measured base tilt (:class:`~.swing.SwingTilt`; both
        gains 0 turn it off)
    touchdown_wait : float >= 0, longest time [s] the lift-off of a swing waits for the
        touch-down of the last one beyond the nominal double support
        (:func:`~.stages.wait_for_touchdown`); a foot without contact at the end of its swing
        then descends until contact (the ground finder's ``grace`` 0). 0 (the default): the
        clock alone, no late descent
    sensing : :class:`~.estimator.Sensing` or None; the stages then read the state estimate
        of the robot's sensors, the simulator's truth (``sim.measure()``) only the fall check
        and the log (None: the stages read the truth)
    heading_tasks : orientation tasks of the IK (``set_target(R)``, ``target``) whose yaw
        follows the feet, e.g. a pelvis orientation task: each tick their target is their
        initial one turned by the mean of the planned sole yaws minus its initial value (the
        torso task of the IK follows the feet by itself)
    terrain : :class:`~robust_mpc.physics.terrain.Terrain` or None (the flat floor): the
        ground under the robot for the fall check only (the controller finds the ground by
        touch-down)

    After :meth:`run`, ``plan`` is the final plan and ``ground`` the
    :class:`~.swing.GroundFinder` of the walk (its ``landings``: the touch-downs found).
    """

    def __init__(
        self,
        simulator: Any,
        ik: Any,
        plan: GaitPlan,
        generator: CartTableGenerator,
        *,
        joint_q_index: Sequence[int],
        q0: Any,
        com_height: float,
        feedback: FeedbackSpec | None = None,
        adaptation: AdaptationSpec | None = None,
        pushes: Sequence[ProjectilePush | ImpulsePush] = (),
        fall_height: float = 0.3,
        fall_tilt: float = 0.8,
        sole_bodies: tuple[str, str] | None = None,
        ik_iterations: int = 2,
        ankle: AnkleSpec | None = None,
        fast_ik: bool = True,
        torque_feedforward: Any = None,
        sole_correction: float = 1.0,
        sole_correction_limit: float = 0.02,
        swing_tilt: tuple[float, ...] = (0.0, 1.0, 0.035, 0.3, 0.2),
        touchdown_wait: float = 0.0,
        heading_tasks: Sequence[Any] = (),
        sensing: Any = None,
        stabiliser: StabiliserSpec | None = None,
        posture: PostureSpec | None = None,
        terrain: Any = None,
    ) -> None:
        _check_walker_args(
            simulator,
            ik,
            joint_q_index=joint_q_index,
            q0=q0,
            com_height=com_height,
            pushes=pushes,
            fall_height=fall_height,
            fall_tilt=fall_tilt,
            ik_iterations=ik_iterations,
        )
        self._ran = False
        self.sole_correction, self.sole_correction_limit = _check_sole_correction(
            sole_correction, sole_correction_limit
        )
        self.swing_tilt_options = _check_swing_tilt(swing_tilt)
        self.touchdown_wait = _check_touchdown_wait(touchdown_wait)
        self.fast_ik = bool(fast_ik)
        self.torque_ff = torque_feedforward
        self.ankle = ankle or AnkleSpec()
        self.sim = simulator
        self.ik = ik
        self.plan0 = plan
        self.plan = plan
        self.gen = generator
        self.Ts = generator.Ts
        self.jq = np.asarray(joint_q_index, dtype=int)
        self.q = np.asarray(q0, dtype=float).copy()
        self.com_height = float(com_height)
        self.feedback = feedback or FeedbackSpec()
        self.adaptation = adaptation or AdaptationSpec()
        self.pushes = tuple(pushes)
        self.fall_height = float(fall_height)
        self.fall_tilt = float(fall_tilt)
        self.sole_bodies = sole_bodies
        self.ik_iterations = int(ik_iterations)
        self.omega = math.sqrt(GRAVITY / generator.zc)
        f0, f1 = plan.footsteps[0], plan.footsteps[1]
        self.heading0 = 0.5 * (f0.yaw + f1.yaw)
        self.heading_tasks = tuple(
            (task, np.array(task.target, dtype=float).copy()) for task in heading_tasks
        )
        self._heading = self.heading0
        self.sensing = sensing
        self._meas: Any = None  # the estimate of the current tick (with sensing)
        self.stabiliser_spec = stabiliser if stabiliser is not None and stabiliser.enabled else None
        self.stabiliser: Stabiliser | None = None
        self.terrain = terrain
        self._fk: Any = None
        self._init_posture(posture)

    def _init_posture(self, posture: PostureSpec | None) -> None:
        """The base tilt feedback's switch (it reads the estimated base rotation: off on the
        simulator's truth, ``sensing`` None)."""
        on = posture is not None and posture.enabled and self.sensing is not None
        self.posture_spec = posture if on else None
        self.posture: PostureFeedback | None = None
        self.swing_tilt: SwingTilt | None = None
        self._posture: PostureCorrection | None = None
        self._turned = False  # the heading tasks' targets are turned by the posture stage

    # ------------------------------------------------------------------ run
    def run(
        self,
        duration: float | None = None,
        *,
        progress: Callable[[float], None] | None = None,
        on_tick: Callable[[float, np.ndarray], None] | None = None,
    ) -> WalkLog:
        """Walk for ``duration`` [s] (default: the plan's duration, or the end of the plan
        as the walk goes if it lengthened it: the timing adaptation, the touch-down wait);
        stops early on a fall.

        A walker runs once: its simulator, IK configuration and plan have moved on (build a
        new one for another walk)."""
        if self._ran:
            raise ProblemDefinitionError(
                "a Walker runs once: build a new one (and its simulator) for another walk"
            )
        dur = self.plan0.duration if duration is None else float(duration)
        if not (math.isfinite(dur) and dur > 0.0):
            raise ProblemDefinitionError(f"duration must be a positive time [s] (got {duration!r})")
        self._ran = True
        K = int(round((dur + (self._longest_delay() if duration is None else 0.0)) / self.Ts))
        state = self.start(K)
        ticks = K
        t_loop0 = time.perf_counter()
        for k in range(K):
            if duration is None and k * self.Ts >= max(dur, state.plan.duration) - 1e-9:
                ticks = k  # the end of the plan as the walk lengthened it
                break
            if not self.tick(k, state):
                ticks = k
                break
            t1 = k * self.Ts + self.Ts
            if progress is not None:
                progress(t1)
            if on_tick is not None:
                on_tick(t1, self.q)
        timing = {**state.timing, "loop": time.perf_counter() - t_loop0}
        self.plan = state.plan
        self.ground = state.ground
        return finish_log(
            state.log,
            ticks,
            plan=state.plan,
            footsteps_nominal=self.plan0.footstep_array.copy(),
            touchdowns=state.touchdowns,
            fall_time=state.fall_time,
            fall_reason=state.fall_reason,
            push=state.push_info,
            hit=self.sim.projectile_hit,
            timing=timing,
            counts={"ticks": ticks, "plan_evaluations": state.windows.evaluations},
            joint_names=tuple(self.sim.joint_names),
            info={
                "generator": self.gen.name,
                "zc": self.gen.zc,
                "Ts": self.Ts,
                "com_height": self.com_height,
                "double_support": float(self.plan0.timing.double_support),
                "contact_events": [] if self.sensing is None else self.sensing.events(),
                "push_detections": (
                    [] if self.sensing is None else list(self.sensing.estimator.push_times)
                ),
                "swing_times": [
                    [ph.swing[1], ph.t_start, ph.t_end]
                    for ph in self.plan0.phases
                    if ph.swing is not None
                ],
                "stepping": st.stepping_record(state, self.plan0),
            },
        )

    def _longest_delay(self) -> float:
        """Upper bound [s] on how much the walk can lengthen its plan: every double support
        by the touch-down wait (and the double-support timing), every swing by the timing
        adaptation's longest swing."""
        ad, tm = self.adaptation, self.plan0.timing
        n = len(self.plan0.footsteps)
        ds = self.touchdown_wait
        if ad.enabled and ad.timing and ad.double_support_timing:
            ds += max(0.0, ad.max_double_support - tm.double_support)
        sw = 0.0
        if ad.enabled and ad.timing and ad.max_swing_duration is not None:
            sw = max(0.0, ad.max_swing_duration - tm.single_support)
        return n * (ds + sw)

    def start(self, K: int) -> st.WalkState:
        """The state before the first of ``K`` ticks: the model on the measured COM, the
        nominal DCM, the generator reset, the log allocated."""
        Ts, gen, plan = self.Ts, self.gen, self.plan0
        meas = self.sim.measure()
        if self.sensing is not None:
            meas = self.sensing.start(self.q, meas)
        X = np.zeros((2, 3))
        X[:, 0] = meas.com[:2]
        nominal = nominal_com_trajectory(self.plan0, zc=gen.zc, Ts=Ts, com0=X[:, 0].copy())
        gen.reset(X.copy(), plan.zmp_reference(np.arange(0, gen.horizon + 1) * Ts))
        fb = self.feedback
        pushes = sorted(self.pushes, key=lambda p: getattr(p, "t_hit", getattr(p, "t", 0.0)))
        if self.torque_ff is not None:
            self.torque_ff.reset()
        if self.stabiliser_spec is not None:
            self.stabiliser = Stabiliser(
                self.stabiliser_spec, sole=plan.sole, omega=self.omega, Ts=Ts
            )
        if self.posture_spec is not None:
            self.posture = PostureFeedback(self.posture_spec, Ts=Ts)
        roll, pitch, deadband, ramp, leak = self.swing_tilt_options
        self.swing_tilt = (
            SwingTilt(gain=(roll, pitch), deadband=deadband, ramp=ramp, leak=leak, Ts=Ts)
            if roll > 0 or pitch > 0
            else None
        )
        state = st.WalkState(
            X=X,
            v_filt=meas.com_velocity[:2].copy(),
            vm_filt=X[:, 1].copy(),
            plan=plan,
            plan_committed=plan,
            q_prev_target=self.q[self.jq].copy(),
            windows=PlanWindows(Ts, gen.horizon),
            swing=SwingReplanner(),
            baseline=st.DcmBaseline(int(round(self.plan0.timing.single_support / Ts)) + 2),
            xi_nominal=nominal[:, :, 0] + nominal[:, :, 1] / self.omega,
            log=new_log(K, len(self.jq), self.q.size),
            pushes=pushes,
            velocity_alpha=Ts / (fb.velocity_filter + Ts) if fb.velocity_filter > 0 else 1.0,
            correction=SoleCorrection(
                self.ik, gain=self.sole_correction, limit=self.sole_correction_limit
            ),
            done_push=[False] * len(pushes),
            ground=GroundFinder(grace=0.0 if self.touchdown_wait > 0.0 else math.inf),
        )
        self._ground_at_start(state)
        return state

    # ------------------------------------------------------------------ one tick
    def tick(self, k: int, s: st.WalkState) -> bool:
        """Tick ``k`` (time ``k Ts``): every stage once; False (and nothing applied) when
        the robot has fallen."""
        sim, gen, Ts = self.sim, self.gen, self.Ts
        t = k * Ts
        s.push_info.update(st.fire_pushes(sim, s.pushes, s.done_push, t, s.plan))
        truth = sim.measure()
        meas = truth if self.sensing is None else self._sense(k, s, truth)
        s.push_time = float(getattr(meas, "push_time", math.nan))
        s.v_filt, s.vm_filt = st.filter_velocities(
            s.v_filt, s.vm_filt, meas.com_velocity[:2], s.X[:, 1], s.velocity_alpha
        )
        reason = st.fall_reason(
            truth,
            fall_height=self.fall_height,
            fall_tilt=self.fall_tilt,
            ground_height=self._ground_under_base(),
        )
        if reason:
            s.fall_time, s.fall_reason = t, reason
            return False
        fb = self.feedback
        if not fb.closed_loop:
            s.X = st.feedback(s.X, meas.com, s.v_filt, fb)
        xi = st.dcm(meas.com, s.v_filt, self.omega)
        xi_nom = s.xi_nominal[min(k, len(s.xi_nominal) - 1)]
        ph, nxt, err, ref, bnd = self._adapt(
            k, s, t=t, xi=xi, xi_nom=xi_nom, forces=meas.foot_forces
        )
        t0 = time.perf_counter()
        if fb.closed_loop:
            Xm, y = st.measured_state(
                meas, s.v_filt, s.X, model_velocity=s.vm_filt, zc=gen.zc, g=gen.g, options=fb
            )
            Xm, y, s.state_error = st.closed_loop_input(
                s.X, Xm, y, s.state_error, zc=gen.zc, g=gen.g, Ts=Ts, options=fb
            )
            u = st.generate(gen, Xm, ref, bnd, zmp=y)
        else:
            Xm, u = s.X, st.generate(gen, s.X, ref, bnd)
        s.timing["generator"] += time.perf_counter() - t0
        zmp_t = gen.zmp(s.X)
        self._record(
            k,
            s,
            t=t,
            meas=truth,
            zmp=zmp_t,
            windows=(ref, bnd),
            u=u,
            ph=ph,
            dcms=(xi, xi_nom, err),
            nxt=nxt,
        )
        if self.stabiliser is not None:
            self._stabilise(k, s, ph=ph, meas=meas, xi=xi, zmp=zmp_t)
        s.X = st.command_step(s.X, Xm, u, gen.model.Ad, gen.model.Bd, options=fb)
        cmd, feet_yaw = self._feet(k, s, ph=ph, meas=meas, t=t)
        if self.posture is not None:
            self._posture = self._posture_stage(s, meas)
        self._inverse_kinematics(k, s, cmd, feet_yaw, ph=ph, t=t)
        self._actuate(k, s, zmp_t)
        return True

    def _sense(self, k: int, s: st.WalkState, truth: Any) -> Any:
        """The state estimate of this tick from the sensors (logged next to the truth)."""
        t0 = time.perf_counter()
        est = self.sensing.measure(truth)
        s.timing["estimator"] = s.timing.get("estimator", 0.0) + time.perf_counter() - t0
        self._meas = est
        s.log["est_com"][k] = est.com
        s.log["est_com_velocity"][k] = est.com_velocity
        s.log["est_cop"][k] = est.cop
        s.log["est_com_kinematic"][k] = est.com_kinematic
        s.log["est_external_force"][k] = est.external_force
        s.log["contact_detected"][k] = est.foot_contacts
        return est

    def _adapt(
        self,
        k: int,
        s: st.WalkState,
        *,
        t: float,
        xi: np.ndarray,
        xi_nom: np.ndarray,
        forces: np.ndarray,
    ):
        """Step adaptation on the plan's phase at tick ``k`` and the lift-off's wait for a
        late touch-down (``forces`` (2,) the measured normal forces [N]); returns the phase,
        the next touch-down (of the plan before the adaptation), the DCM error and the
        windows."""
        t0 = time.perf_counter()
        ph = s.windows.phase_at(s.plan, k)
        nxt = s.windows.next_touchdown(s.plan, k)
        err = st.adapt(
            s,
            phase=ph,
            t=t,
            Ts=self.Ts,
            xi=xi,
            xi_nominal=xi_nom,
            stance_sole=self._stance_sole(s.plan, ph),
            footsteps_nominal=self.plan0.footstep_array,
            options=self.adaptation,
            omega=self.omega,
            zc=self.gen.zc,
        )
        if st.wait_for_touchdown(
            s, phase=ph, t=t, Ts=self.Ts, forces=forces, max_wait=self.touchdown_wait
        ):
            ph = s.windows.phase_at(s.plan, k)
        ref, bnd = s.windows.windows(s.plan, k)
        s.timing["plan"] += time.perf_counter() - t0
        return ph, nxt, err, ref, bnd

    def _feet(self, k: int, s: st.WalkState, *, ph: Phase, meas: Any, t: float):
        """Sole commands at ``t + Ts`` (swing re-planned) and the ankle compliance; returns
        the commands (2, 3) and the plan's yaws (2,)."""
        feet_position, feet_yaw, feet_contact = s.windows.feet_at(s.plan, k + 1)
        cmd = st.swing_commands(s.swing, s.plan, ph, feet_position, feet_contact, t=t, Ts=self.Ts)
        swing = None if ph.swing is None else s.plan.footsteps[ph.swing[1]]
        cmd = s.ground.commands(  # the heights of the ground found by touch-down
            cmd,
            swing_foot=None if swing is None else swing.side.index,
            target=None if swing is None else swing.pose,
            t_lift=ph.t_start,
            t_touchdown=ph.t_end,
            forces=meas.foot_forces,
            t=t,
            Ts=self.Ts,
            measure=lambda f: self._sole_height(s, f),
        )
        s.log["feet_command"][k] = cmd
        if self.stabiliser is None and self.ankle.enabled:
            s.tilt = st.ankle(
                s.tilt,
                stance=st.stance_foot(ph.swing is not None, feet_contact),
                meas=meas,
                zmp_model=self.gen.zmp(s.X),
                stance_pose=s.plan.footsteps[ph.contacts[0]].pose,
                sole_box=s.plan.sole.local_box,
                options=self.ankle,
                Ts=self.Ts,
            )
        s.log["ankle_tilt"][k] = s.tilt
        return cmd, feet_yaw

    def _stabilise(
        self, k: int, s: st.WalkState, *, ph: Phase, meas: Any, xi: np.ndarray, zmp: np.ndarray
    ) -> None:
        """The stabiliser at tick ``k`` (:mod:`.stabiliser`): its corrections of the IK
        targets into ``s.com_offset``, ``s.sole_height`` and ``s.tilt``."""
        t0 = time.perf_counter()
        assert self.stabiliser is not None
        relative = self.stabiliser.spec.frame == "stance"
        stance = self._stance_sole(s.plan, ph) if relative else None
        if stance is not None:  # the measured stance sole minus the planned one, held in DS
            s.stance_offset = stance[0] - np.array(s.plan.footsteps[ph.contacts[0]].pose[:2])
        pos, yaw, contact = s.windows.feet_at(s.plan, k)
        out = st.stabilise(
            self.stabiliser,
            meas,
            dcm=xi,
            dcm_model=s.X[:, 0] + s.vm_filt / self.omega,
            zmp_model=zmp,
            feet=np.column_stack([pos[:, :2], yaw]),
            planned_contact=contact > 0.5,
            offset=s.stance_offset if relative else None,
        )
        s.com_offset, s.sole_height, s.tilt = out.com_offset, out.sole_height, out.tilt
        for key, val in (
            ("zmp_desired", out.zmp_desired + self._stabiliser_offset(s)),  # in the world
            ("force_share", out.force_share),
            ("com_offset", out.com_offset),
            ("sole_height", out.sole_height),
        ):
            s.log[key][k] = val
        s.timing["stabiliser"] = s.timing.get("stabiliser", 0.0) + time.perf_counter() - t0

    def _stabiliser_offset(self, s: st.WalkState) -> np.ndarray:
        """The offset of the stabiliser's frame from the world (2,) [m]."""
        assert self.stabiliser is not None
        return s.stance_offset if self.stabiliser.spec.frame == "stance" else np.zeros(2)

    # ------------------------------------------------------------------ stage helpers
    def _measured_soles(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The sole frames (left, right; ``(position (3,), rotation (3, 3))``): the state
        estimate's with sensing once it runs, else the forward kinematics of the joint
        encoders and the pelvis orientation through the IK's kinematic model."""
        if self._meas is not None and getattr(self._meas, "sole_poses", None) is not None:
            return list(self._meas.sole_poses)
        import pinocchio as pin

        if self._fk is None:
            self._fk = (self.ik.model.createData(), (self.ik.left_task, self.ik.right_task))
        data, tasks = self._fk
        q = self.q.copy()
        q[self.jq] = self.sim.joint_positions()
        w, x, y, z = self.sim.base_pose()[1]
        q[3:7] = (x, y, z, w)
        pin.framesForwardKinematics(self.ik.model, data, q)
        return [(data.oMf[t.frame_id].translation, data.oMf[t.frame_id].rotation) for t in tasks]

    def _sole_height(self, s: st.WalkState, f: int) -> float:
        """Measured height [m] of sole ``f`` at its touch-down: the other foot's ground
        height plus the height of sole ``f`` above it (:meth:`_measured_soles`)."""
        soles = self._measured_soles()
        dz = float(soles[f][0][2] - soles[1 - f][0][2])
        return float(s.ground.height[1 - f]) + dz

    def _ground_at_start(self, s: st.WalkState) -> None:
        """The slope under the initial stance, from the measured sole pitch."""
        pitch = [
            math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
            for R in (sole[1] for sole in self._measured_soles())
        ]
        s.ground.start(float(np.mean(pitch)))

    def _ground_under_base(self) -> float:
        """Height of the terrain under the base [m] (ground truth, for the fall check)."""
        if self.terrain is None or self.terrain.flat:
            return 0.0
        p = self.sim.base_pose()[0]
        return float(self.terrain.height_at(p[0], p[1]))

    def _stance_sole(self, plan: GaitPlan, ph: Phase) -> tuple[np.ndarray, float] | None:
        """Measured ``(position (2,), yaw)`` of the stance sole in single support (the
        estimated sole pose with sensing)."""
        if ph.swing is None or (self.sole_bodies is None and self.sensing is None):
            return None
        side = plan.footsteps[ph.swing[1] - 1].side.index
        if self.sensing is not None:
            p, R = self._meas.sole_poses[side]
        elif self.sole_bodies is not None:
            p, R = self.sim.body_pose(self.sole_bodies[side])
        return p[:2], math.atan2(R[1, 0], R[0, 0])

    def _record(
        self,
        k: int,
        s: st.WalkState,
        *,
        t: float,
        meas: Any,
        zmp: np.ndarray,
        windows: tuple[np.ndarray, np.ndarray],
        u: np.ndarray,
        ph: Phase,
        dcms: tuple[np.ndarray, np.ndarray, np.ndarray],
        nxt: tuple[int, float] | None,
    ) -> None:
        """The log of tick ``k`` (state at ``t``, the plan after the adaptation); ``dcms``
        the measured and nominal DCM and the DCM error."""
        sim, plan = self.sim, s.plan
        (ref, bnd), (xi, xi_nom, err) = windows, dcms
        finite = bool(np.all(np.isfinite(meas.cop)))
        soles = None
        if finite and self.sole_bodies is not None:
            soles = [sim.body_pose(nm) for nm in self.sole_bodies]
        next_step = None
        if nxt is not None:  # in the stance foot's frame
            a, b = plan.footsteps[nxt[0]], plan.footsteps[nxt[0] - 1]
            c, s_ = math.cos(b.yaw), math.sin(b.yaw)
            dx, dy = a.x - b.x, a.y - b.y
            next_step = (c * dx + s_ * dy, abs(-s_ * dx + c * dy))
        write_tick(
            s.log,
            k,
            t=t,
            meas=meas,
            X=s.X,
            zmp_model=zmp,
            reference=ref,
            bounds=bnd,
            jerk=u,
            swinging=ph.swing is not None,
            cop_violation=s.windows.support_violation(plan, k, meas.cop) if finite else None,
            sole_poses=soles,
            contact_planned=s.windows.feet_at(plan, k)[2],
            q_measured=sim.joint_positions(),
            base_pose=sim.base_pose(),
            projectile=sim.projectile_position() if sim.projectile_launched else None,
            dcm=xi,
            dcm_nominal=xi_nom,
            dcm_error=err,
            next_step=next_step,
        )

    def _inverse_kinematics(
        self, k: int, s: st.WalkState, cmd: np.ndarray, feet_yaw: np.ndarray, *, ph: Phase, t: float
    ) -> None:
        """IK for the model COM (``com_height`` above the support height found by touch-down)
        and the corrected sole targets (turned to the slope found, the swing sole against
        the measured base tilt)."""
        t0 = time.perf_counter()
        com_t = np.array([s.X[0, 0], s.X[1, 0], self.com_height + s.ground.level])
        com_t[:2] += s.com_offset
        raised = cmd.copy()
        raised[:, 2] += s.sole_height
        tilt = s.tilt + s.ground.sole_tilt()  # the ankle's and the slope found
        if self._posture is not None and self._posture.turns_soles:
            tilt = tilt + self._posture.soles
        lpose, rpose = sole_targets(raised, feet_yaw, tilt, s.sole_offset)
        if self.swing_tilt is not None:
            lpose, rpose = self._swing_tilt(s, ph, t, (lpose, rpose))
        self._follow_heading(0.5 * (float(feet_yaw[0]) + float(feet_yaw[1])))
        posture = self._posture
        self.q = solve_ik(
            self.ik,
            self.q,
            com=com_t,
            left=lpose,
            right=rpose,
            iterations=self.ik_iterations,
            fast=self.fast_ik,
            torso_turn=posture.torso if posture is not None and posture.turns_torso else None,
        )
        s.log["sole_correction"][k] = s.sole_offset
        if self.sole_correction > 0.0:
            s.sole_offset = s.correction.update(self.q, cmd, s.sole_offset)
        s.timing["ik"] += time.perf_counter() - t0

    def _swing_tilt(self, s: st.WalkState, ph: Phase, t: float, poses: tuple) -> tuple:
        """The sole targets with the swing sole turned back against the measured base tilt
        (:class:`~.swing.SwingTilt`; the estimate's base rotation, or the truth's)."""
        assert self.swing_tilt is not None
        if self.sensing is not None:
            R = self._meas.base_rotation
        else:
            R = quaternion_matrix(self.sim.base_pose()[1])
        foot = None if ph.swing is None else s.plan.footsteps[ph.swing[1]].side.index
        progress = (t + self.Ts - ph.t_start) / max(ph.duration, self.Ts)
        return self.swing_tilt.apply(
            poses, swing_foot=foot, progress=progress, tilt=base_tilt_error(R, self.q[3:7])
        )

    def _follow_heading(self, heading: float) -> None:
        """Turn the targets of the heading tasks to ``heading`` [rad] (the mean planned sole
        yaw, unwrapped: the plan's yaws are continuous), tilted by the posture stage."""
        turned = self._posture is not None and self._posture.turns_torso
        if heading == self._heading and not (turned or self._turned):
            return
        self._heading, self._turned = heading, turned
        turn = heading - self.heading0
        c, s_ = math.cos(turn), math.sin(turn)
        Rz = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        if turned:
            assert self._posture is not None
            Rz = PostureFeedback.turn(Rz, self._posture.torso)
        for task, target0 in self.heading_tasks:
            task.set_target(Rz @ target0)

    def _posture_stage(self, s: st.WalkState, meas: Any) -> PostureCorrection:
        """The base tilt feedback of this tick (:mod:`.posture`) from the estimate."""
        assert self.posture is not None
        t0 = time.perf_counter()
        out = self.posture.update(
            meas.base_rotation,
            soles=(meas.sole_poses[0][1], meas.sole_poses[1][1]),
            contact=meas.foot_contacts,
            ground=s.ground.sole_tilt(),
        )
        s.timing["posture"] = s.timing.get("posture", 0.0) + time.perf_counter() - t0
        return out

    def _actuate(self, k: int, s: st.WalkState, zmp_t: np.ndarray) -> None:
        """Torque feed-forward, joint targets, one tick of physics."""
        qt = self.q[self.jq]
        s.log["q_target"][k] = qt
        s.log["q"][k] = self.q
        t0 = time.perf_counter()
        tau = st.feed_forward(self.torque_ff, self.q, zmp_t)
        if tau is not None:
            s.log["torque_ff"][k] = tau
        s.timing["feedforward"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        s.q_prev_target = st.actuate(self.sim, qt, s.q_prev_target, tau, Ts=self.Ts)
        s.timing["physics"] += time.perf_counter() - t0


def _check_touchdown_wait(value: Any) -> float:
    """The validated ``touchdown_wait`` [s]: a finite number >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ProblemDefinitionError(
            f"touchdown_wait must be a number of seconds >= 0 (got {type(value).__name__})"
        )
    w = float(value)
    if not (math.isfinite(w) and w >= 0.0):
        raise ProblemDefinitionError(f"touchdown_wait must be a finite time >= 0 [s] (got {w})")
    return w


def _check_swing_tilt(options: Any) -> tuple[float, float, float, float, float]:
    """The validated ``swing_tilt`` ``(roll_gain, pitch_gain, deadband, ramp, leak)`` of
    :class:`Walker`."""
    try:
        roll, pitch, deadband, ramp, leak = (float(v) for v in options)
    except (TypeError, ValueError):
        raise ProblemDefinitionError(
            "swing_tilt must be (roll_gain, pitch_gain, deadband, ramp, leak), five numbers "
            f"(got {options!r})"
        ) from None
    check_swing_tilt(roll, pitch, deadband, ramp, leak)
    return roll, pitch, deadband, ramp, leak


def _check_sole_correction(gain: Any, limit: Any) -> tuple[float, float]:
    """The validated ``(sole_correction, sole_correction_limit)`` of :class:`Walker`."""
    gain, limit = float(gain), float(limit)
    if not 0.0 <= gain <= 1.0:
        raise ProblemDefinitionError(f"sole_correction must be a gain in [0, 1] (got {gain})")
    if not (math.isfinite(limit) and limit > 0.0):
        raise ProblemDefinitionError(
            f"sole_correction_limit must be a positive length [m] (got {limit})"
        )
    return gain, limit


def _check_walker_args(
    simulator: Any,
    ik: Any,
    *,
    joint_q_index: Sequence[int],
    q0: Any,
    com_height: float,
    pushes: Sequence[Any],
    fall_height: float,
    fall_tilt: float,
    ik_iterations: int,
) -> None:
    """Named errors for the :class:`Walker` arguments that its stages would trip over."""

    def number(name: str, value: Any, ok: Callable[[float], bool], want: str) -> None:
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if not (math.isfinite(v) and ok(v)):
            raise ProblemDefinitionError(f"{name} must be {want} (got {value!r})")

    number("com_height", com_height, lambda v: v > 0.0, "a positive height [m]")
    number("fall_height", fall_height, lambda v: v >= 0.0, "a height >= 0 [m]")
    number("fall_tilt", fall_tilt, lambda v: 0.0 < v <= math.pi, "an angle in (0, pi] [rad]")
    if isinstance(ik_iterations, bool) or not isinstance(ik_iterations, int) or ik_iterations < 1:
        raise ProblemDefinitionError(
            f"ik_iterations must be an integer >= 1 (got {ik_iterations!r})"
        )
    n_joints = len(simulator.joint_names)
    if len(joint_q_index) != n_joints:
        raise ProblemDefinitionError(
            f"joint_q_index must give one index per simulator joint ({n_joints}; "
            f"got {len(joint_q_index)})"
        )
    nq = int(ik.model.nq)
    if np.asarray(q0).shape != (nq,):
        raise ProblemDefinitionError(
            f"q0 must have shape ({nq},) like the IK model (got {np.asarray(q0).shape})"
        )
    for i, p in enumerate(pushes):
        if not isinstance(p, (ProjectilePush, ImpulsePush)):
            raise ProblemDefinitionError(
                f"pushes[{i}] must be a ProjectilePush or an ImpulsePush (got {type(p).__name__})"
            )
    if sum(isinstance(p, ProjectilePush) for p in pushes) > 1:
        raise ProblemDefinitionError("pushes may hold at most one ProjectilePush (one ball)")
