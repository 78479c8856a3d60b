"""What each robot needs to walk in physics, one table per robot: :class:`WalkProfile`.

A profile states the robot's default gait and posture (walk-spec values by dotted name:
COM height, step length, width, cycle, double-support share, swing height, number of
steps, fall height, the push) and its physics (servo gains, armature and damping, contact,
sole thickness, base and torso bodies). ``robust-mpc walk --robot talos`` uses the TALOS
table; a field the user sets keeps the user's value (see
:func:`robust_mpc.walking.spec.resolve_defaults`).

Servo gains. The legs' position gain scales with the gravity torque ``m g h`` the servos
hold (robot mass ``m``, COM height ``h``) and the velocity gain also with ``sqrt(h)`` (the
pendulum time scale), from COMAN's 1500 N m/rad and 30 N m s/rad at 28.9 kg and 0.50 m
(:func:`scaled_gains`); the upper body is softer. Pushes. The paper's push is a 0.5 kg
ball at 11 m/s on COMAN (28.9 kg): the push of another robot has the same speed and a
ball mass scaled by the mass ratio, so that the COM velocity change is the same.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from robust_mpc.exceptions import RobotDescriptionError

__all__ = ["WalkProfile", "profile", "walkable", "scaled_gains", "COMAN_MASS", "PAPER_PUSH"]

#: COMAN's mass [kg] (our description) and the paper's push (ball mass [kg], speed [m/s])
COMAN_MASS = 28.9
PAPER_PUSH = (0.5, 11.0)


def scaled_gains(mass: float, com_height: float) -> tuple[float, float]:
    """Leg ``(kp [N m/rad], kd [N m s/rad])`` of a robot of ``mass`` [kg] and COM height
    [m], scaled from COMAN's (1500, 30) at 28.9 kg and 0.50 m."""
    r = (mass * com_height) / (COMAN_MASS * 0.50)
    return round(1500.0 * r, -1), round(30.0 * r * math.sqrt(com_height / 0.50), 0)


def _push_mass(mass: float) -> float:
    """Ball mass [kg] giving a robot of ``mass`` [kg] the paper's COM velocity change."""
    return round(PAPER_PUSH[0] * mass / COMAN_MASS, 3)


def _push_impulse(mass: float) -> float:
    """Impulse [N s] giving a robot of ``mass`` [kg] the COM velocity change of the paper's
    ball on COMAN (its momentum 5.5 N s on 28.9 kg: 0.19 m/s)."""
    return round(PAPER_PUSH[0] * PAPER_PUSH[1] * mass / COMAN_MASS, 2)


@dataclass(frozen=True)
class WalkProfile:
    """A robot's walking defaults and physics.

    Attributes
    ----------
    name : str, registry name
    spec : mapping dotted walk-spec name -> value, the robot's defaults
    base_body : str, floating base link
    torso_body : str, the body pushes aim at
    foot_bodies : (2,) bodies carrying the sole geoms (left, right)
    servo : dict of :class:`~robust_mpc.physics.model.ServoGains` arguments
    sole_thickness : float, height of the sole boxes [m]
    leg_joints : per side (hip pitch, knee, ankle pitch) joint names of the knee bend
    """

    name: str
    spec: Mapping[str, Any]
    base_body: str
    torso_body: str
    foot_bodies: tuple[str, str]
    servo: Mapping[str, Any]
    sole_thickness: float = 0.01
    leg_joints: tuple[tuple[str, str, str], ...] = ()
    contact_args: Mapping[str, Any] = field(default_factory=dict)

    @property
    def servos(self):
        """The :class:`~robust_mpc.physics.model.ServoGains` of the robot."""
        from robust_mpc.physics.model import ServoGains

        return ServoGains(**dict(self.servo))

    @property
    def contact(self):
        """The :class:`~robust_mpc.physics.model.ContactParameters` of the robot."""
        from robust_mpc.physics.model import ContactParameters

        return ContactParameters(**dict(self.contact_args))


_COMAN = WalkProfile(
    name="coman",
    spec={},  # the walk spec's defaults are COMAN's (the paper's gait)
    base_body="Waist",
    torso_body="DWYTorso",
    foot_bodies=("LFoot", "RFoot"),
    # legs stiff, upper body softer; armature ~ rotor inertia x gear ratio^2
    servo={
        "kp": 1500.0,
        "kd": 30.0,
        "armature": 0.1,
        "damping": 0.5,
        "overrides": {
            "Waist": (800.0, 20.0),
            "RSh": (300.0, 6.0),
            "LSh": (300.0, 6.0),
            "RElb": (300.0, 6.0),
            "LElb": (300.0, 6.0),
        },
    },
)

# TALOS (PAL Robotics, talos_reduced): 90.3 kg, COM 0.877 m in its half sitting
_TALOS_MASS, _TALOS_H = 90.3, 0.85
_TALOS = WalkProfile(
    name="talos",
    spec={
        "plant.com_height": _TALOS_H,
        "generator.model_zc": _TALOS_H,
        "gait.n_steps": 10,
        "gait.step_length": 0.20,
        "gait.step_cycle": 0.6,
        "gait.double_support_fraction": 0.25,
        "gait.swing_height": 0.05,
        "plant.fall_height": 0.60,
        # with the base tilt feedback TALOS's default walk ends 36 mm off its plan (24 mm
        # without)
        "posture.enabled": False,
        "push.mass": _push_mass(_TALOS_MASS),
        "push.impulse": _push_impulse(_TALOS_MASS),
    },
    base_body="base_link",
    torso_body="torso_2_link",
    foot_bodies=("left_sole_link", "right_sole_link"),
    servo={
        "kp": scaled_gains(_TALOS_MASS, _TALOS_H)[0],
        "kd": scaled_gains(_TALOS_MASS, _TALOS_H)[1],
        "armature": 0.3,
        "damping": 2.0,
        "overrides": {
            "torso": (3000.0, 80.0),
            "arm": (300.0, 8.0),
            "arm_left_5": (30.0, 1.0),
            "arm_right_5": (30.0, 1.0),
            "arm_left_6": (60.0, 1.5),
            "arm_right_6": (60.0, 1.5),
            "arm_left_7": (60.0, 1.5),
            "arm_right_7": (60.0, 1.5),
            "gripper": (10.0, 0.3),
            "head": (60.0, 1.5),
        },
    },
    leg_joints=tuple(
        (f"leg_{s}_3_joint", f"leg_{s}_4_joint", f"leg_{s}_5_joint") for s in ("left", "right")
    ),
)

# Unitree G1 (29 DoF): 33.3 kg, COM 0.68 m with the knees bent 0.6 rad
_G1_MASS, _G1_H = 33.3, 0.66
_G1 = WalkProfile(
    name="g1",
    spec={
        "plant.com_height": _G1_H,
        "generator.model_zc": _G1_H,
        "gait.n_steps": 10,
        "gait.step_length": 0.15,
        "gait.step_width": 0.18,
        "gait.step_cycle": 0.6,
        "gait.double_support_fraction": 0.30,
        "gait.swing_height": 0.04,
        "plant.fall_height": 0.45,
        # the stabiliser's foot force difference control at COMAN's 0.02 m/s tips G1 over
        # sideways while it stands after a walk (45 deg at 4.26 s of the 2-step walk)
        "stabiliser.force_gain": 0.01,
        # with the path feedback (COMAN's limits of 3 cm and 0.035 rad per step) G1's
        # 10-step walk falls at 4.5 s without a push; without it G1 walks and takes the push
        "adaptation.path_feedback": False,
        # G1's landings tilt its base by up to 5 deg, past the base tilt feedback's dead
        # band: with it the 10-step walk falls at 2.45 s
        "posture.enabled": False,
        "push.mass": _push_mass(_G1_MASS),
        "push.impulse": _push_impulse(_G1_MASS),
    },
    base_body="pelvis",
    torso_body="torso_link",
    foot_bodies=("left_sole", "right_sole"),
    servo={
        "kp": scaled_gains(_G1_MASS, _G1_H)[0],
        "kd": scaled_gains(_G1_MASS, _G1_H)[1],
        "armature": 0.1,
        "damping": 1.0,
        "overrides": {
            "waist": (1200.0, 30.0),
            "left_shoulder": (150.0, 4.0),
            "right_shoulder": (150.0, 4.0),
            "left_elbow": (150.0, 4.0),
            "right_elbow": (150.0, 4.0),
            "left_wrist": (40.0, 1.0),
            "right_wrist": (40.0, 1.0),
        },
    },
    leg_joints=tuple(
        (f"{s}_hip_pitch_joint", f"{s}_knee_joint", f"{s}_ankle_pitch_joint")
        for s in ("left", "right")
    ),
)

_PROFILES: dict[str, WalkProfile] = {p.name: p for p in (_COMAN, _TALOS, _G1)}


def walkable() -> tuple[str, ...]:
    """The robots with a physics profile (the choices of ``plant.robot``)."""
    return tuple(_PROFILES)


def profile(name: str) -> WalkProfile:
    """The :class:`WalkProfile` of a registry robot.

    Raises
    ------
    RobotDescriptionError
        the robot has no physics profile (one line naming the robots that have one).
    """
    key = str(name).strip().lower()
    if key not in _PROFILES:
        raise RobotDescriptionError(
            f"robot {name!r} has no physics model: the robots that walk in physics are "
            f"{', '.join(_PROFILES)}"
        )
    return _PROFILES[key]
