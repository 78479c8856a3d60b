"""The robot's sensors on the simulator: pelvis IMU, joint encoders, ankle force/torque.

:class:`Sensors` reads, once per control tick, what a humanoid like COMAN carries:

* a pelvis IMU at the base body's origin, in the base frame: the orientation (a unit
  quaternion ``w x y z``, world from base), the gyro (angular velocity of the base in its
  own frame [rad/s]) and the accelerometer (specific force ``R^T (a - g)`` of the base
  origin in the base frame [m/s^2], ``g = (0, 0, -9.81)``: at rest it reads ``+9.81`` up);
* the joint encoders: positions [rad] and velocities by differentiation of the encoder
  positions over the tick [rad/s] (what a drive reports);
* a six-axis force/torque sensor per foot, in the sensor frame (the foot body's frame):
  the contact force on the foot and its moment about the sensor origin [N, N m].

Each channel gets white Gaussian noise (std ``noise``), a constant bias per run (drawn once
with std ``bias``) and each sensor kind a delay (a ring buffer of past readings, the delay
rounded to control ticks). Everything is drawn from one seeded generator: a run is
reproducible. The orientation noise and bias are small rotations (rotation vectors)
composed on the right of the true orientation.

The truth read here is MuJoCo's state (``qpos``, ``qvel``, ``qacc`` of the base free joint,
the joint angles) and the contact wrench of each foot (``Measurement.foot_wrenches``, world
frame) turned into the foot frame.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError

__all__ = ["GRAVITY_VECTOR", "SensorParameters", "SensorReadings", "Sensors", "delay_ticks"]

#: gravity acceleration in the world [m/s^2]
GRAVITY_VECTOR = np.array([0.0, 0.0, -9.81])

_CHANNELS = ("orientation", "gyro", "accel", "encoder", "force", "torque")
_KINDS = ("imu", "encoder", "ft")


@dataclass(frozen=True)
class SensorParameters:
    """Noise (white, std per sample), bias (std of the constant per-run offset) and delay
    of each sensor; the defaults of :class:`~robust_mpc.walking.spec.SensorsSpec`.

    Attributes
    ----------
    orientation_noise, orientation_bias : IMU orientation, per axis [rad]
    gyro_noise, gyro_bias : [rad/s]
    accel_noise, accel_bias : [m/s^2]
    encoder_noise, encoder_bias : joint angles [rad]
    force_noise, force_bias : F/T forces [N]
    torque_noise, torque_bias : F/T moments [N m]
    imu_delay, encoder_delay, ft_delay : latency of each sensor kind [s]
    seed : seed of the noise and the biases
    """

    orientation_noise: float = 0.0087
    orientation_bias: float = 0.0035
    gyro_noise: float = 0.005
    gyro_bias: float = 0.002
    accel_noise: float = 0.05
    accel_bias: float = 0.02
    encoder_noise: float = 1.1e-4
    encoder_bias: float = 2e-4
    force_noise: float = 0.2
    force_bias: float = 0.5
    torque_noise: float = 0.005
    torque_bias: float = 0.02
    imu_delay: float = 0.005
    encoder_delay: float = 0.005
    ft_delay: float = 0.005
    seed: int = 0

    def __post_init__(self) -> None:
        for ch in _CHANNELS:
            for what in ("noise", "bias"):
                _non_negative(f"{ch}_{what}", getattr(self, f"{ch}_{what}"))
        for kind in _KINDS:
            _non_negative(f"{kind}_delay", getattr(self, f"{kind}_delay"))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ProblemDefinitionError(f"seed must be an integer >= 0 (got {self.seed!r})")

    @classmethod
    def from_spec(cls, spec: Any) -> SensorParameters:
        """From a :class:`~robust_mpc.walking.spec.SensorsSpec`: every noise and bias
        scaled by ``noise_scale``, ``delay`` added to each kind's own delay."""
        k = float(spec.noise_scale)
        values: dict[str, Any] = {"seed": int(spec.seed)}
        for ch in _CHANNELS:
            for what in ("noise", "bias"):
                values[f"{ch}_{what}"] = k * float(getattr(spec, f"{ch}_{what}"))
        for kind in _KINDS:
            values[f"{kind}_delay"] = float(spec.delay) + float(getattr(spec, f"{kind}_delay"))
        return cls(**values)


def _non_negative(name: str, value: Any) -> None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v >= 0.0):
        raise ProblemDefinitionError(f"{name} must be a finite number >= 0 (got {value!r})")


def delay_ticks(delay: float, Ts: float) -> int:
    """A delay [s] in control ticks of ``Ts`` [s] (rounded to the nearest tick)."""
    return int(round(float(delay) / float(Ts) + 1e-9))


@dataclass(frozen=True)
class SensorReadings:
    """One tick's readings (each of its sensor's delayed sample).

    Attributes
    ----------
    t : time of the reading [s]
    imu_time, encoder_time, ft_time : times the delivered samples were taken [s]
    orientation : (4,) IMU orientation quaternion ``w x y z`` (world from base)
    gyro : (3,) angular velocity in the base frame [rad/s]
    accelerometer : (3,) specific force in the base frame [m/s^2]
    joint_positions, joint_velocities : (n,) encoder angles [rad] and their rate [rad/s]
    ft_wrenches : (n_feet, 6) force [N] and moment about the sensor origin [N m] in each
        foot's sensor frame
    """

    t: float
    imu_time: float
    encoder_time: float
    ft_time: float
    orientation: np.ndarray
    gyro: np.ndarray
    accelerometer: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    ft_wrenches: np.ndarray


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``w x y z``."""
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_quaternion(v: np.ndarray) -> np.ndarray:
    """Quaternion ``w x y z`` of the rotation vector ``v`` [rad]."""
    x, y, z = np.asarray(v, dtype=float).tolist()
    a = math.sqrt(x * x + y * y + z * z)
    if a < 1e-12:
        return np.array([1.0, 0.5 * x, 0.5 * y, 0.5 * z])
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * x, s * y, s * z])


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a b`` of quaternions ``w x y z``."""
    aw, ax, ay, az = np.asarray(a, dtype=float).tolist()
    bw, bx, by, bz = np.asarray(b, dtype=float).tolist()
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


class Sensors:
    """The sensor model of the module docstring on a :class:`~.sim.Simulator`.

    Parameters
    ----------
    simulator : Simulator
    parameters : SensorParameters
    Ts : control period [s] (one :meth:`read` per tick)
    """

    def __init__(self, simulator: Any, parameters: SensorParameters, *, Ts: float) -> None:
        if not isinstance(parameters, SensorParameters):
            raise ProblemDefinitionError(
                f"parameters must be a SensorParameters (got {type(parameters).__name__})"
            )
        Ts = float(Ts)
        if not (math.isfinite(Ts) and Ts > 0.0):
            raise ProblemDefinitionError(f"Ts must be a positive period [s] (got {Ts!r})")
        self.sim = simulator
        self.params = parameters
        self.Ts = Ts
        phys = simulator.physics
        self._n = len(phys.joint_names)
        self._feet = tuple(int(b) for b in phys.foot_bodies)
        self._base_q = int(phys.base_qpos_adr)
        self._base_v = int(phys.base_dof_adr)
        self.delays = {k: delay_ticks(getattr(parameters, f"{k}_delay"), Ts) for k in _KINDS}
        self._rng = np.random.default_rng(parameters.seed)
        p, n, nf = parameters, self._n, len(self._feet)
        draw = self._rng.standard_normal
        self.biases = {
            "orientation": p.orientation_bias * draw(3),
            "gyro": p.gyro_bias * draw(3),
            "accel": p.accel_bias * draw(3),
            "encoder": p.encoder_bias * draw(n),
            "force": p.force_bias * draw((nf, 3)),
            "torque": p.torque_bias * draw((nf, 3)),
        }
        self._noise_std = np.concatenate(
            [
                np.full(3, p.orientation_noise),
                np.full(3, p.gyro_noise),
                np.full(3, p.accel_noise),
                np.full(n, p.encoder_noise),
                np.tile(np.r_[np.full(3, p.force_noise), np.full(3, p.torque_noise)], nf),
            ]
        )
        self._bias_vec = np.concatenate(
            [
                self.biases["orientation"],
                self.biases["gyro"],
                self.biases["accel"],
                self.biases["encoder"],
                np.hstack([self.biases["force"], self.biases["torque"]]).reshape(-1),
            ]
        )
        self._buffers: dict[str, deque] = {}
        self._q_prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the ring buffers (the next :meth:`read` fills them with its sample)."""
        self._buffers = {}
        self._q_prev = None

    def truth(self, measurement: Any) -> dict[str, np.ndarray]:
        """The noise-free channels now: orientation (4,), gyro, accel (3,), encoder (n,),
        ft (n_feet, 6) in the foot frames (from ``measurement.foot_wrenches``)."""
        d = self.sim.data
        a, v = self._base_q, self._base_v
        quat = d.qpos[a + 3 : a + 7].copy()
        R = quaternion_matrix(quat)
        gyro = d.qvel[v + 3 : v + 6].copy()
        accel = R.T @ (d.qacc[v : v + 3] - GRAVITY_VECTOR)
        ft = np.empty((len(self._feet), 6))
        W = np.asarray(measurement.foot_wrenches, dtype=float)
        for i, b in enumerate(self._feet):  # world -> foot frame: v_f = Rf^T v
            ft[i] = (W[i].reshape(2, 3) @ d.xmat[b].reshape(3, 3)).reshape(6)
        return {
            "orientation": quat,
            "gyro": gyro,
            "accel": accel,
            "encoder": self.sim.joint_positions(),
            "ft": ft,
        }

    def read(self, measurement: Any) -> SensorReadings:
        """The readings of this tick: the truth now (``measurement`` is the simulator's
        :class:`~.sim.Measurement` of this tick, for the contact wrenches) with noise and
        bias, each kind delivered from its ring buffer."""
        tr = self.truth(measurement)
        n, nf = self._n, len(self._feet)
        e = self._bias_vec + self._noise_std * self._rng.standard_normal(self._noise_std.size)
        quat = quaternion_product(tr["orientation"], rotation_quaternion(e[0:3]))
        quat /= np.linalg.norm(quat)
        q = tr["encoder"] + e[9 : 9 + n]
        qd = np.zeros(n) if self._q_prev is None else (q - self._q_prev) / self.Ts
        self._q_prev = q
        t = float(self.sim.t)
        samples = {
            "imu": (t, quat, tr["gyro"] + e[3:6], tr["accel"] + e[6:9]),
            "encoder": (t, q, qd),
            "ft": (t, tr["ft"] + e[9 + n :].reshape(nf, 6)),
        }
        out = {}
        for kind, sample in samples.items():
            buf = self._buffers.get(kind)
            if buf is None:
                buf = deque([sample] * (self.delays[kind] + 1), maxlen=self.delays[kind] + 1)
                self._buffers[kind] = buf
            else:
                buf.append(sample)
            out[kind] = buf[0]
        imu, enc, ft = out["imu"], out["encoder"], out["ft"]
        return SensorReadings(
            t=t,
            imu_time=imu[0],
            encoder_time=enc[0],
            ft_time=ft[0],
            orientation=imu[1],
            gyro=imu[2],
            accelerometer=imu[3],
            joint_positions=enc[1],
            joint_velocities=enc[2],
            ft_wrenches=ft[1],
        )
