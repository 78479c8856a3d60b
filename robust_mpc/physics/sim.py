"""Stepping a :class:`~.model.PhysicsModel`: servo targets, measurements, pushes.

:class:`Simulator` advances MuJoCo by physics steps of ``model.opt.timestep`` (<= 1 ms) and
offers what a walking controller running at a slower control period needs:

* :meth:`Simulator.set_targets`: joint position and velocity targets of the PD servos;
  :meth:`Simulator.advance` ramps the position target linearly from the previous one to
  the new one over the control period (the velocity target is held), so that the servo
  reference is continuous;
* measurements (:meth:`Simulator.measure`): the robot's COM position and velocity
  (``subtree_com`` and ``subtree_linvel`` of the base body, i.e. the robot without the
  projectile), the centre of pressure from the floor contact forces, the vertical force
  under each foot, the base height, and whether any robot geom other than a sole touches
  the floor;
* pushes: :meth:`Simulator.launch_projectile` (a free body aimed at a point with a
  horizontal speed; it crosses the gap on a ballistic arc chosen so that it arrives at the
  target height, gravity included) and :meth:`Simulator.apply_impulse` (a constant force on
  a body for a short time: the impulse mode used by sweeps).

Centre of pressure. For contacts on the flat floor ``z = 0`` with contact points ``p_i``
and normal forces ``f_i`` (from :func:`mujoco.mj_contactForce`), the CoP is
``sum_i f_i p_i / sum_i f_i``: the point of the floor where the moment of the contact
forces has no horizontal component, i.e. the measured ZMP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from .model import PARK_POSITION, PhysicsModel, ProjectileSpec

__all__ = ["Measurement", "Simulator", "ProjectileHit", "aim_projectile"]


@dataclass(frozen=True)
class Measurement:
    """What the controller reads after a control period.

    Attributes
    ----------
    t : float, simulation time [s]
    com, com_velocity : (3,) arrays, robot COM and its velocity [m, m/s]
    cop : (2,) array, centre of pressure of the floor contacts [m] (NaN without contact)
    normal_force : float, total vertical contact force on the robot [N]
    foot_forces : (n_feet,) array, vertical force under each foot body [N]
    foot_wrenches : (n_feet, 6) array, contact wrench on each foot body in the world frame:
        force ``[fx, fy, fz]`` [N] and moment ``[mx, my, mz]`` about the foot body's origin
        [N m] (zero without contact)
    foot_cops : (n_feet, 2) array, centre of pressure under each foot body [m] (NaN
        without contact)
    base_height : float, height of the base body origin [m]
    base_tilt : float, angle of the base z axis from the vertical [rad]
    other_contact : bool, a robot geom other than a sole touches the floor
    """

    t: float
    com: np.ndarray
    com_velocity: np.ndarray
    cop: np.ndarray
    normal_force: float
    foot_forces: np.ndarray
    foot_wrenches: np.ndarray
    foot_cops: np.ndarray
    base_height: float
    base_tilt: float
    other_contact: bool


@dataclass(frozen=True)
class ProjectileHit:
    """First contact of the projectile with the robot.

    Attributes
    ----------
    t : float, time of the first contact [s]
    velocity : (3,) array, projectile velocity at the step before that contact [m/s]
    speed : float [m/s]
    momentum : (3,) array, ``mass * velocity`` [N s]
    position : (3,) array, projectile centre then [m]
    geom : int, robot geom hit
    """

    t: float
    velocity: np.ndarray
    speed: float
    momentum: np.ndarray
    position: np.ndarray
    geom: int


def aim_projectile(
    target, *, speed: float, direction=(1.0, 0.0), flight_time: float, gravity: float = 9.81
) -> tuple[np.ndarray, np.ndarray]:
    """Start position and velocity of a ball reaching ``target`` after ``flight_time``.

    The ball moves horizontally along ``direction`` at ``speed`` [m/s]; its vertical launch
    velocity ``g T / 2`` makes it arrive at the target height (its vertical velocity at
    arrival is ``-g T / 2``, e.g. -0.25 m/s for T = 50 ms).

    Returns
    -------
    (position (3,), velocity (3,))
    """
    d = np.asarray(direction, dtype=float).reshape(2)
    n = float(np.linalg.norm(d))
    if n == 0:
        raise ProblemDefinitionError("direction must be a non-zero horizontal vector")
    d = d / n
    T = float(flight_time)
    if not T > 0:
        raise ProblemDefinitionError(f"flight_time must be > 0 (got {flight_time!r})")
    tgt = np.asarray(target, dtype=float).reshape(3)
    vel = np.array([speed * d[0], speed * d[1], 0.5 * gravity * T])
    pos = tgt - np.array([speed * d[0] * T, speed * d[1] * T, 0.0])
    return pos, vel


class Simulator:
    """MuJoCo stepping with servo targets, measurements and pushes.

    Parameters
    ----------
    physics : PhysicsModel
    """

    def __init__(self, physics: PhysicsModel) -> None:
        import mujoco

        self._mj: Any = mujoco
        self.physics = physics
        self.model: Any = physics.model
        self.data: Any = mujoco.MjData(self.model)
        n = len(physics.joint_names)
        self._q_target = np.zeros(n)
        self._q_target_prev = np.zeros(n)
        self._qd_target = np.zeros(n)
        self._force_body: int | None = None
        self._force = np.zeros(3)
        self._force_until = -1.0
        self._hit: ProjectileHit | None = None
        self._proj_launched = False
        self._proj_prev_vel = np.zeros(3)
        ngeom = int(self.model.ngeom)
        self._robot_geoms = np.zeros(ngeom, dtype=np.bool_)
        self._robot_geoms[list(physics.robot_geoms)] = True
        self._foot_geoms = np.zeros(ngeom, dtype=np.bool_)
        self._foot_geoms[list(physics.foot_geoms)] = True
        self._ground_geoms = np.zeros(ngeom, dtype=np.bool_)
        self._ground_geoms[list(physics.ground_geoms or {physics.floor_geom})] = True
        self._geom_foot = np.full(ngeom, -1, dtype=np.int64)
        self._body_ids: dict[str, int] = {}
        for k, b in enumerate(physics.foot_bodies):
            self._geom_foot[self.model.geom_bodyid == b] = k
        self._cf = np.zeros(6)
        # the lookups of measure() as lists (a list index is cheaper than an array's)
        self._geom_lists = (
            self._ground_geoms.tolist(),
            self._robot_geoms.tolist(),
            self._foot_geoms.tolist(),
        )
        self._foot_body_ids = [int(b) for b in physics.foot_bodies]
        self.steps = 0

    # ------------------------------------------------------------------ state
    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def set_configuration(self, base_position, base_quaternion_wxyz, joints) -> None:
        """Set the robot's configuration (velocities zero) and the servo targets to it.

        Parameters
        ----------
        base_position : (3,) [m]
        base_quaternion_wxyz : (4,) (MuJoCo order w, x, y, z)
        joints : (n,) joint angles in :attr:`PhysicsModel.joint_names` order [rad]
        """
        p = self.physics
        q = np.asarray(joints, dtype=float).reshape(-1)
        if q.size != len(p.joint_names):
            raise ProblemDefinitionError(
                f"joints must have {len(p.joint_names)} entries (got {q.size})"
            )
        a = p.base_qpos_adr
        self.data.qpos[a : a + 3] = np.asarray(base_position, dtype=float)
        quat = np.asarray(base_quaternion_wxyz, dtype=float)
        self.data.qpos[a + 3 : a + 7] = quat / np.linalg.norm(quat)
        self.data.qpos[p.qpos_adr] = q
        self.data.qvel[:] = 0.0
        self.park_projectile()
        self._q_target[:] = q
        self._q_target_prev[:] = q
        self._qd_target[:] = 0.0
        self._apply_ctrl(1.0)
        self._mj.mj_forward(self.model, self.data)

    def joint_positions(self) -> np.ndarray:
        """Measured joint angles (:attr:`PhysicsModel.joint_names` order) [rad]."""
        return self.data.qpos[self.physics.qpos_adr].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self.physics.dof_adr].copy()

    def joint_torques(self) -> np.ndarray:
        """Actuator torque per joint (position + velocity servo) [N m]."""
        return self.data.qfrc_actuator[self.physics.dof_adr].copy()

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(position (3,), quaternion w x y z (4,))`` of the base."""
        a = self.physics.base_qpos_adr
        return self.data.qpos[a : a + 3].copy(), self.data.qpos[a + 3 : a + 7].copy()

    # ------------------------------------------------------------------ servos
    def set_targets(self, q_target, qd_target=None, torque=None) -> None:
        """New joint targets for the next :meth:`advance` [rad, rad/s].

        ``torque`` (n,) [N m] is a feed-forward torque of the servos, realised as the
        position offset ``torque / kp`` of each PD servo's target: exact while the servo
        torque stays inside its effort limit (the limit clips the sum, as a real drive).
        """
        n = len(self.physics.joint_names)
        q = np.asarray(q_target, dtype=float).reshape(-1)
        if q.size != n:
            raise ProblemDefinitionError(f"q_target must have {n} entries (got {q.size})")
        if torque is not None:
            tau = np.asarray(torque, dtype=float).reshape(-1)
            if tau.size != n or not np.all(np.isfinite(tau)):
                raise ProblemDefinitionError(
                    f"torque must have {n} finite entries (got shape {np.shape(torque)})"
                )
            kp = self.physics.kp
            if np.any(kp <= 0):
                raise ProblemDefinitionError("a torque feed-forward needs kp > 0 on every servo")
            q = q + tau / kp
        self._q_target_prev[:] = self._q_target
        self._q_target[:] = q
        if qd_target is None:
            self._qd_target[:] = 0.0
        else:
            self._qd_target[:] = np.asarray(qd_target, dtype=float).reshape(n)

    def _apply_ctrl(self, s: float, step: np.ndarray | None = None) -> None:
        """Servo targets at the fraction ``s`` of the ramp; ``step``: the ramp's
        ``target - previous target`` (computed once per :meth:`advance`)."""
        p = self.physics
        if step is None:
            step = self._q_target - self._q_target_prev
        self.data.ctrl[p.position_actuators] = self._q_target_prev + s * step
        self.data.ctrl[p.velocity_actuators] = self._qd_target

    # ------------------------------------------------------------------ stepping
    def advance(self, duration: float) -> None:
        """Simulate ``duration`` [s] (rounded to physics steps), ramping the servo targets."""
        dt = self.physics.timestep
        n = max(1, int(round(duration / dt)))
        mj, m, d = self._mj, self.model, self.data
        pb = self.physics.projectile_body
        step = self._q_target - self._q_target_prev
        for i in range(n):
            self._apply_ctrl((i + 1) / n, step)
            if self._force_body is not None:
                if d.time < self._force_until - 1e-12:
                    d.xfrc_applied[self._force_body, :3] = self._force
                else:
                    d.xfrc_applied[self._force_body, :3] = 0.0
                    self._force_body = None
            if pb is not None and self._proj_launched and self._hit is None:
                a = self._projectile_adr()[1]
                self._proj_prev_vel = d.qvel[a : a + 3].copy()
                self._proj_prev_pos = d.xpos[pb].copy()
                self._proj_prev_t = float(d.time)
            mj.mj_step(m, d)
            self.steps += 1
            if pb is not None and self._proj_launched and self._hit is None:
                self._check_hit()

    def _check_hit(self) -> None:
        d = self.data
        pg = int(self.model.body_geomadr[self.physics.projectile_body])
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if pg in (g1, g2):
                other = g2 if g1 == pg else g1
                if self._robot_geoms[other]:
                    v = self._proj_prev_vel
                    mass = float(self._projectile_spec().mass)
                    self._hit = ProjectileHit(
                        t=self._proj_prev_t,
                        velocity=v.copy(),
                        speed=float(np.linalg.norm(v)),
                        momentum=mass * v,
                        position=self._proj_prev_pos,
                        geom=other,
                    )
                    return

    # ------------------------------------------------------------------ measurements
    def measure(self) -> Measurement:
        """COM state, centre of pressure, foot forces, base height and fall contacts."""
        mj, m, d = self._mj, self.model, self.data
        p = self.physics
        mj.mj_subtreeVel(m, d)
        b = p.base_body
        com = d.subtree_com[b].copy()
        vel = d.subtree_linvel[b].copy()
        fz_sum = 0.0
        mom = np.zeros(2)
        feet = np.zeros(len(p.foot_bodies))
        wrenches = np.zeros((len(p.foot_bodies), 6))
        foot_mom = np.zeros((len(p.foot_bodies), 2))
        other = False
        if d.ncon:
            other, fz_sum = self._contact_sums(mom, feet, wrenches, foot_mom)
        cop = mom / fz_sum if fz_sum > 0 else np.full(2, np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            cops = np.where(feet[:, None] > 0, foot_mom / feet[:, None], np.nan)
        a = p.base_qpos_adr
        w, x, y, z = d.qpos[a + 3 : a + 7]
        cos_tilt = 1.0 - 2.0 * (x * x + y * y)
        return Measurement(
            t=float(d.time),
            com=com,
            com_velocity=vel,
            cop=cop,
            normal_force=fz_sum,
            foot_forces=feet,
            foot_wrenches=wrenches,
            foot_cops=cops,
            base_height=float(d.qpos[a + 2]),
            base_tilt=float(math.acos(max(-1.0, min(1.0, cos_tilt)))),
            other_contact=other,
        )

    def _contact_sums(
        self, mom: np.ndarray, feet: np.ndarray, wrenches: np.ndarray, foot_mom: np.ndarray
    ) -> tuple[bool, float]:
        """Sum the floor contacts into ``mom`` (2,), ``feet`` (n_feet,), ``wrenches``
        (n_feet, 6) and ``foot_mom`` (n_feet, 2) in place (contact order, the arithmetic of
        one contact at a time); returns ``(other_contact, total normal force [N])``."""
        mj, m, d = self._mj, self.model, self.data
        ground, robot, foot = self._geom_lists
        con = d.contact
        g1s, g2s = con.geom1.tolist(), con.geom2.tolist()
        pos, frames = con.pos, con.frame
        cf, geom_foot, xpos = self._cf, self._geom_foot, d.xpos
        fz_sum = m0 = m1 = 0.0
        other = False
        for i in range(d.ncon):
            g1, g2 = g1s[i], g2s[i]
            if ground[g1]:
                g = g2
            elif ground[g2]:
                g = g1
            else:
                continue
            if not robot[g]:
                continue
            if not foot[g]:
                other = True
                continue
            mj.mj_contactForce(m, d, i, cf)
            fn = float(cf[0])  # normal force in the contact frame (normal = +z)
            if fn <= 0:
                continue
            px, py, pz = pos[i].tolist()
            fz_sum += fn
            m0 += fn * px
            m1 += fn * py
            k = int(geom_foot[g])
            if k >= 0:
                feet[k] += fn
                foot_mom[k, 0] += fn * px
                foot_mom[k, 1] += fn * py
                # the contact frame's rows are its axes in the world; the force acts on geom2
                f = frames[i].reshape(3, 3).T @ cf[:3]
                if g == g1:
                    f = -f
                wrenches[k, :3] += f
                fx, fy, fz = f.tolist()
                bx, by, bz = xpos[self._foot_body_ids[k]].tolist()
                rx, ry, rz = px - bx, py - by, pz - bz
                wrenches[k, 3] += ry * fz - rz * fy
                wrenches[k, 4] += rz * fx - rx * fz
                wrenches[k, 5] += rx * fy - ry * fx
        mom[0], mom[1] = m0, m1
        return other, fz_sum

    def robot_momentum(self) -> np.ndarray:
        """Linear momentum of the robot (without the projectile) [N s]."""
        self._mj.mj_subtreeVel(self.model, self.data)
        return self.physics.robot_mass * self.data.subtree_linvel[self.physics.base_body].copy()

    def _body_id(self, name: str) -> int:
        """MuJoCo id of a body (raises a named error for an unknown body)."""
        i = self._body_ids.get(name)
        if i is None:
            i = int(self._mj.mj_name2id(self.model, self._mj.mjtObj.mjOBJ_BODY, name))
            if i < 0:
                raise ProblemDefinitionError(f"no body {name!r} in the physics model")
            self._body_ids[name] = i
        return i

    def body_position(self, name: str) -> np.ndarray:
        """World position of a body's origin [m]."""
        return self.data.xpos[self._body_id(name)].copy()

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(position (3,) [m], rotation matrix (3, 3))`` of a body's frame in the world."""
        i = self._body_id(name)
        return self.data.xpos[i].copy(), self.data.xmat[i].reshape(3, 3).copy()

    def body_yaw(self, name: str) -> float:
        """Heading of a body's x axis about the vertical [rad]."""
        R = self.data.xmat[self._body_id(name)].reshape(3, 3)
        return math.atan2(R[1, 0], R[0, 0])

    def body_geom_center(self, name: str) -> np.ndarray:
        """World position of the centre of a body's first collision geom [m] (e.g. the
        middle of the torso box, the default height of a push)."""
        bid = self._body_id(name)
        geoms = [g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == bid]
        if not geoms:
            raise ProblemDefinitionError(f"body {name!r} has no collision geom")
        return self.data.geom_xpos[geoms[0]].copy()

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joints in the order of targets and measurements."""
        return tuple(self.physics.joint_names)

    def body_velocity(self, name: str) -> np.ndarray:
        """World linear velocity of a body's origin [m/s]."""
        i = self._body_id(name)
        out = np.zeros(6)
        self._mj.mj_objectVelocity(self.model, self.data, self._mj.mjtObj.mjOBJ_BODY, i, out, 0)
        return out[3:].copy()

    # ------------------------------------------------------------------ pushes
    def _projectile_spec(self) -> ProjectileSpec:
        spec = self.physics.projectile
        if spec is None or self.physics.projectile_body is None:
            raise ProblemDefinitionError(
                "the physics model has no projectile (build it with projectile=ProjectileSpec())"
            )
        return spec

    def _projectile_adr(self) -> tuple[int, int]:
        """``(qpos address, dof address)`` of the projectile's free joint."""
        p = self.physics
        if p.projectile_qpos_adr is None or p.projectile_dof_adr is None:
            raise ProblemDefinitionError(
                "the physics model has no projectile (build it with projectile=ProjectileSpec())"
            )
        return p.projectile_qpos_adr, p.projectile_dof_adr

    def park_projectile(self) -> None:
        """Put the projectile at rest on the floor far from the robot."""
        p = self.physics
        if p.projectile_body is None:
            return
        a, v = self._projectile_adr()
        r = self._projectile_spec().radius
        self.data.qpos[a : a + 7] = [PARK_POSITION[0], PARK_POSITION[1], r, 1, 0, 0, 0]
        self.data.qvel[v : v + 6] = 0.0
        self._proj_launched = False
        self._hit = None

    def launch_projectile(self, position, velocity) -> None:
        """Place the projectile at ``position`` with linear ``velocity`` (no spin)."""
        a, v = self._projectile_adr()
        self.data.qpos[a : a + 3] = np.asarray(position, dtype=float)
        self.data.qpos[a + 3 : a + 7] = [1, 0, 0, 0]
        self.data.qvel[v : v + 3] = np.asarray(velocity, dtype=float)
        self.data.qvel[v + 3 : v + 6] = 0.0
        self._proj_launched = True
        self._hit = None
        self._proj_prev_vel = np.asarray(velocity, dtype=float).copy()
        self._proj_prev_pos = np.asarray(position, dtype=float).copy()
        self._proj_prev_t = self.t

    def launch_projectile_at(
        self,
        body: str,
        *,
        height: float,
        speed: float,
        direction=(1.0, 0.0),
        flight_time: float = 0.05,
    ) -> dict:
        """Throw the projectile at the rear surface of ``body`` (predicted at arrival).

        The rear surface along the direction of flight is the minimum over the corners of
        the body's collision geoms' bounding boxes, moved with the body's velocity over
        ``flight_time``; the ball (centre at ``height`` [m], horizontal ``speed`` [m/s]) is
        aimed so that its surface touches it then (:func:`aim_projectile`).

        Returns
        -------
        dict with ``launch_t`` [s], ``launch_position`` and ``launch_velocity`` (lists) and
        the projectile ``mass`` [kg]
        """
        spec = self._projectile_spec()
        bid = self._body_id(body)
        d = np.asarray(direction, dtype=float)
        for name, value in (("height", height), ("speed", speed), ("flight_time", flight_time)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ProblemDefinitionError(f"{name} must be a positive number (got {value!r})")
        if d.shape != (2,) or not np.all(np.isfinite(d)) or not np.any(d):
            raise ProblemDefinitionError(
                f"direction must be a non-zero horizontal vector (got {direction!r})"
            )
        d = d / np.linalg.norm(d)
        # rear surface along the direction of flight: min over the body's geoms' AABB corners
        rear = np.inf
        centre = self.data.xpos[bid].copy()
        for g in range(self.model.ngeom):
            if int(self.model.geom_bodyid[g]) != bid:
                continue
            R = self.data.geom_xmat[g].reshape(3, 3)
            c = self.data.geom_xpos[g] + R @ self.model.geom_aabb[g, :3]
            h = np.abs(R) @ self.model.geom_aabb[g, 3:]
            rear = min(rear, float(c[:2] @ d - np.abs(h[:2]) @ np.abs(d)))
        vel = self.body_velocity(body)
        rear_at = rear + float(vel[:2] @ d) * flight_time
        lateral = centre[:2] + vel[:2] * flight_time
        along = rear_at - spec.radius
        target_xy = lateral - (lateral @ d) * d + along * d
        pos, v = aim_projectile(
            [target_xy[0], target_xy[1], height],
            speed=speed,
            direction=d,
            flight_time=flight_time,
        )
        self.launch_projectile(pos, v)
        return {
            "launch_t": self.t,
            "launch_position": pos.tolist(),
            "launch_velocity": v.tolist(),
            "mass": spec.mass,
        }

    @property
    def projectile_launched(self) -> bool:
        """The projectile was launched and has not been parked since."""
        return self._proj_launched

    @property
    def projectile_hit(self) -> ProjectileHit | None:
        """The first contact of the projectile with the robot since its launch, if any."""
        return self._hit

    def projectile_position(self) -> np.ndarray | None:
        p = self.physics
        if p.projectile_body is None:
            return None
        return self.data.xpos[p.projectile_body].copy()

    def projectile_velocity(self) -> np.ndarray | None:
        p = self.physics
        if p.projectile_body is None:
            return None
        a = self._projectile_adr()[1]
        return self.data.qvel[a : a + 3].copy()

    def apply_impulse(self, body: str, impulse, *, duration: float = 0.01) -> None:
        """Apply ``impulse`` (3,) [N s] to a body's COM as a constant force over ``duration``."""
        i = self._body_id(body)
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            raise ProblemDefinitionError(f"duration must be a positive time [s] (got {duration!r})")
        J = np.asarray(impulse, dtype=float)
        if J.shape != (3,) or not np.all(np.isfinite(J)):
            raise ProblemDefinitionError(
                f"impulse must be 3 finite numbers [N s] (got {impulse!r})"
            )
        if self._force_body is not None:  # one applied force at a time: the new one replaces it
            self.data.xfrc_applied[self._force_body, :3] = 0.0
        self._force_body = i
        self._force = J / duration
        self._force_until = self.t + duration
