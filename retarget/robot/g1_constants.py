"""Facts about the Unitree G1 29-DoF (rev 1.0): kinematics, inertials, motors, gains and the standing pose.

This module is the one place where numbers about the robot live; :mod:`robostriker.retarget.robot.g1_model`
builds the MuJoCo model from them and :mod:`robostriker.retarget.robot.urdf` writes them out as URDF.

Sources (see ``data/robots/g1/ORIGIN.md`` for details):

- Body poses, joint axes and ranges, and inertials are those of the official rev 1.0 MJCF
  ``g1_29dof_rev_1_0`` as shipped in mjlab 1.6.0 (``asset_zoo/robots/unitree_g1/xmls/g1.xml``).
- Motor effort and velocity limits, rotor inertias and gear ratios are those in mjlab 1.6.0's
  ``unitree_g1/g1_constants.py``; the joint armature is the rotor inertia reflected through the
  two-stage planetary gearbox, and the PD gains follow mjlab's derivation.

Conventions: SI units, Z-up, quaternions in (w, x, y, z) order. Body poses are relative to the parent
body; inertials are expressed in the body frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

NAME = "g1"
REVISION = "29dof_rev_1_0"
"""The official model name is ``g1_29dof_rev_1_0``; earlier revisions differ in the waist and torso."""

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


# -- Motors ------------------------------------------------------------------------------------------


def reflected_inertia_two_stage(rotor_inertia: Vec3, gear_ratio: Vec3) -> float:
    """Rotor inertia of a two-stage planetary gearbox as seen at the output shaft.

    Args:
        rotor_inertia: inertias of the motor rotor, the first and the second planet stage [kg m^2].
        gear_ratio: the reduction of each stage; the first entry is the rotor itself and must be 1.

    Returns:
        The reflected inertia [kg m^2]: every stage's inertia is scaled by the square of the
        reduction between it and the output.
    """
    if gear_ratio[0] != 1.0:
        raise ValueError(f"gear_ratio: expected the rotor's own ratio 1 first, got {gear_ratio[0]}")
    return (
        rotor_inertia[0] * (gear_ratio[1] * gear_ratio[2]) ** 2
        + rotor_inertia[1] * gear_ratio[2] ** 2
        + rotor_inertia[2]
    )


@dataclass(frozen=True)
class Motor:
    """One joint drive: a Unitree actuator or a pair of them acting through a linkage.

    Attributes:
        name: the actuator model, e.g. ``"7520-14"``.
        effort: peak torque at the joint [N m].
        velocity: no-load speed limit at the joint [rad/s].
        armature: reflected rotor inertia at the joint [kg m^2].
    """

    name: str
    effort: float
    velocity: float
    armature: float


MOTOR_5020 = Motor(
    name="5020",
    effort=25.0,
    velocity=37.0,
    armature=reflected_inertia_two_stage((0.139e-4, 0.017e-4, 0.169e-4), (1.0, 1.0 + 46 / 18, 1.0 + 56 / 16)),
)
MOTOR_7520_14 = Motor(
    name="7520-14",
    effort=88.0,
    velocity=32.0,
    armature=reflected_inertia_two_stage((0.489e-4, 0.098e-4, 0.533e-4), (1.0, 4.5, 1.0 + 48 / 22)),
)
MOTOR_7520_22 = Motor(
    name="7520-22",
    effort=139.0,
    velocity=20.0,
    armature=reflected_inertia_two_stage((0.489e-4, 0.109e-4, 0.738e-4), (1.0, 4.5, 5.0)),
)
MOTOR_4010 = Motor(
    name="4010",
    effort=5.0,
    velocity=22.0,
    armature=reflected_inertia_two_stage((0.068e-4, 0.0, 0.0), (1.0, 5.0, 5.0)),
)
# The ankles and the waist roll/pitch are driven by two 5020 motors through a four-bar linkage. Its
# exact geometry is not published, so, as mjlab does, the linkage is taken as 1:1 in the nominal
# configuration: the two motors' torques and armatures add, the speed limit stays that of one motor.
MOTOR_2X5020 = Motor(
    name="2x5020",
    effort=2.0 * MOTOR_5020.effort,
    velocity=MOTOR_5020.velocity,
    armature=2.0 * MOTOR_5020.armature,
)

MOTORS: tuple[Motor, ...] = (MOTOR_5020, MOTOR_7520_14, MOTOR_7520_22, MOTOR_4010, MOTOR_2X5020)


# -- Bodies and joints -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Inertial:
    """Mass properties of one body.

    Attributes:
        mass: [kg].
        com: centre of mass in the body frame [m].
        quat: orientation of the principal axes in the body frame (wxyz).
        diag: principal moments of inertia about the centre of mass [kg m^2].
    """

    mass: float
    com: Vec3
    quat: Quat
    diag: Vec3


@dataclass(frozen=True)
class Joint:
    """A revolute joint at the origin of its child body.

    Attributes:
        name: the official joint name, e.g. ``"left_hip_pitch_joint"``.
        axis: the rotation axis in the child body frame (a unit vector).
        lower: lower position limit [rad].
        upper: upper position limit [rad].
        motor: the drive behind the joint.
    """

    name: str
    axis: Vec3
    lower: float
    upper: float
    motor: Motor


@dataclass(frozen=True)
class Body:
    """One rigid link of the robot.

    Attributes:
        name: the official body name, e.g. ``"left_hip_pitch_link"``.
        parent: the parent body's name (``"world"`` for the floating base).
        pos: the body origin in the parent frame at zero joint angles [m].
        quat: the body orientation in the parent frame at zero joint angles (wxyz; the official
            values, normalised by the model compiler).
        inertial: the body's mass properties.
        joint: the joint between parent and body; ``None`` for the floating base.
    """

    name: str
    parent: str
    pos: Vec3
    quat: Quat
    inertial: Inertial
    joint: Joint | None


X: Vec3 = (1.0, 0.0, 0.0)
Y: Vec3 = (0.0, 1.0, 0.0)
Z: Vec3 = (0.0, 0.0, 1.0)

# MuJoCo's depth-first body order of the official model: pelvis, left leg, right leg, waist, torso,
# left arm, right arm. The joint order (and so the qpos layout) follows from it.
BODIES: tuple[Body, ...] = (
    Body(
        "pelvis",
        "world",
        (0.0, 0.0, 0.793),
        IDENTITY,
        Inertial(
            3.813, (0.0, 0.0, -0.07605), (1.0, 0.0, -0.000399148, 0.0), (0.010549, 0.0093089, 0.0079184)
        ),
        None,
    ),
    # Left leg.
    Body(
        "left_hip_pitch_link",
        "pelvis",
        (0.0, 0.064452, -0.1027),
        IDENTITY,
        Inertial(
            1.35,
            (0.002741, 0.047791, -0.02606),
            (0.954862, 0.293964, 0.0302556, 0.030122),
            (0.00181517, 0.00153422, 0.00116212),
        ),
        Joint("left_hip_pitch_joint", Y, -2.5307, 2.8798, MOTOR_7520_14),
    ),
    Body(
        "left_hip_roll_link",
        "left_hip_pitch_link",
        (0.0, 0.052, -0.030465),
        (0.996179, 0.0, -0.0873386, 0.0),
        Inertial(
            1.52,
            (0.029812, -0.001045, -0.087934),
            (0.977808, -1.97119e-05, 0.205576, -0.0403793),
            (0.00254986, 0.00241169, 0.00148755),
        ),
        Joint("left_hip_roll_joint", X, -0.5236, 2.9671, MOTOR_7520_22),
    ),
    Body(
        "left_hip_yaw_link",
        "left_hip_roll_link",
        (0.025001, 0.0, -0.12412),
        IDENTITY,
        Inertial(
            1.702,
            (-0.057709, -0.010981, -0.15078),
            (0.600598, 0.15832, 0.223482, 0.751181),
            (0.00776166, 0.00717575, 0.00160139),
        ),
        Joint("left_hip_yaw_joint", Z, -2.7576, 2.7576, MOTOR_7520_14),
    ),
    Body(
        "left_knee_link",
        "left_hip_yaw_link",
        (-0.078273, 0.0021489, -0.17734),
        (0.996179, 0.0, 0.0873386, 0.0),
        Inertial(
            1.932,
            (0.005457, 0.003964, -0.12074),
            (0.923418, -0.0327699, 0.0158246, 0.382067),
            (0.0113804, 0.0112778, 0.00146458),
        ),
        Joint("left_knee_joint", Y, -0.087267, 2.8798, MOTOR_7520_22),
    ),
    Body(
        "left_ankle_pitch_link",
        "left_knee_link",
        (0.0, -9.4445e-05, -0.30001),
        IDENTITY,
        Inertial(
            0.074,
            (-0.007269, 0.0, 0.011137),
            (0.603053, 0.369225, 0.369225, 0.603053),
            (1.89e-05, 1.40805e-05, 6.9195e-06),
        ),
        Joint("left_ankle_pitch_joint", Y, -0.87267, 0.5236, MOTOR_2X5020),
    ),
    Body(
        "left_ankle_roll_link",
        "left_ankle_pitch_link",
        (0.0, 0.0, -0.017558),
        IDENTITY,
        Inertial(
            0.608,
            (0.026505, 0.0, -0.016425),
            (-0.000481092, 0.728482, -0.000618967, 0.685065),
            (0.00167218, 0.0016161, 0.000217621),
        ),
        Joint("left_ankle_roll_joint", X, -0.2618, 0.2618, MOTOR_2X5020),
    ),
    # Right leg.
    Body(
        "right_hip_pitch_link",
        "pelvis",
        (0.0, -0.064452, -0.1027),
        IDENTITY,
        Inertial(
            1.35,
            (0.002741, -0.047791, -0.02606),
            (0.954862, -0.293964, 0.0302556, -0.030122),
            (0.00181517, 0.00153422, 0.00116212),
        ),
        Joint("right_hip_pitch_joint", Y, -2.5307, 2.8798, MOTOR_7520_14),
    ),
    Body(
        "right_hip_roll_link",
        "right_hip_pitch_link",
        (0.0, -0.052, -0.030465),
        (0.996179, 0.0, -0.0873386, 0.0),
        Inertial(
            1.52,
            (0.029812, 0.001045, -0.087934),
            (0.977808, 1.97119e-05, 0.205576, 0.0403793),
            (0.00254986, 0.00241169, 0.00148755),
        ),
        Joint("right_hip_roll_joint", X, -2.9671, 0.5236, MOTOR_7520_22),
    ),
    Body(
        "right_hip_yaw_link",
        "right_hip_roll_link",
        (0.025001, 0.0, -0.12412),
        IDENTITY,
        Inertial(
            1.702,
            (-0.057709, 0.010981, -0.15078),
            (0.751181, 0.223482, 0.15832, 0.600598),
            (0.00776166, 0.00717575, 0.00160139),
        ),
        Joint("right_hip_yaw_joint", Z, -2.7576, 2.7576, MOTOR_7520_14),
    ),
    Body(
        "right_knee_link",
        "right_hip_yaw_link",
        (-0.078273, -0.0021489, -0.17734),
        (0.996179, 0.0, 0.0873386, 0.0),
        Inertial(
            1.932,
            (0.005457, -0.003964, -0.12074),
            (0.923439, 0.0345276, 0.0116333, -0.382012),
            (0.011374, 0.0112843, 0.00146452),
        ),
        Joint("right_knee_joint", Y, -0.087267, 2.8798, MOTOR_7520_22),
    ),
    Body(
        "right_ankle_pitch_link",
        "right_knee_link",
        (0.0, 9.4445e-05, -0.30001),
        IDENTITY,
        Inertial(
            0.074,
            (-0.007269, 0.0, 0.011137),
            (0.603053, 0.369225, 0.369225, 0.603053),
            (1.89e-05, 1.40805e-05, 6.9195e-06),
        ),
        Joint("right_ankle_pitch_joint", Y, -0.87267, 0.5236, MOTOR_2X5020),
    ),
    Body(
        "right_ankle_roll_link",
        "right_ankle_pitch_link",
        (0.0, 0.0, -0.017558),
        IDENTITY,
        Inertial(
            0.608,
            (0.026505, 0.0, -0.016425),
            (0.000481092, 0.728482, 0.000618967, 0.685065),
            (0.00167218, 0.0016161, 0.000217621),
        ),
        Joint("right_ankle_roll_joint", X, -0.2618, 0.2618, MOTOR_2X5020),
    ),
    # Waist and torso.
    Body(
        "waist_yaw_link",
        "pelvis",
        (0.0, 0.0, 0.0),
        IDENTITY,
        Inertial(
            0.214,
            (0.003494, 0.000233, 0.018034),
            (0.289697, 0.591001, -0.337795, 0.672821),
            (0.000163531, 0.000107714, 0.000102205),
        ),
        Joint("waist_yaw_joint", Z, -2.618, 2.618, MOTOR_7520_14),
    ),
    Body(
        "waist_roll_link",
        "waist_yaw_link",
        (-0.0039635, 0.0, 0.044),
        IDENTITY,
        Inertial(0.086, (0.0, 2.3e-05, 0.0), (0.5, 0.5, -0.5, 0.5), (8.245e-06, 7.079e-06, 6.339e-06)),
        Joint("waist_roll_joint", X, -0.52, 0.52, MOTOR_2X5020),
    ),
    Body(
        "torso_link",
        "waist_roll_link",
        (0.0, 0.0, 0.0),
        IDENTITY,
        Inertial(
            7.818,
            (0.00203158, 0.000339683, 0.184568),
            (0.999803, -6.03319e-05, 0.0198256, 0.00131986),
            (0.121847, 0.109825, 0.0273735),
        ),
        Joint("waist_pitch_joint", Y, -0.52, 0.52, MOTOR_2X5020),
    ),
    # Left arm.
    Body(
        "left_shoulder_pitch_link",
        "torso_link",
        (0.0039563, 0.10022, 0.24778),
        (0.990264, 0.139201, 1.38722e-05, -9.86868e-05),
        Inertial(
            0.718,
            (0.0, 0.035892, -0.011628),
            (0.654152, 0.0130458, -0.326267, 0.68225),
            (0.000465864, 0.000432842, 0.000406394),
        ),
        Joint("left_shoulder_pitch_joint", Y, -3.0892, 2.6704, MOTOR_5020),
    ),
    Body(
        "left_shoulder_roll_link",
        "left_shoulder_pitch_link",
        (0.0, 0.038, -0.013831),
        (0.990268, -0.139172, 0.0, 0.0),
        Inertial(
            0.643,
            (-0.000227, 0.00727, -0.063243),
            (0.701256, -0.0196223, -0.00710317, 0.712604),
            (0.000691311, 0.000618011, 0.000388977),
        ),
        Joint("left_shoulder_roll_joint", X, -1.5882, 2.2515, MOTOR_5020),
    ),
    Body(
        "left_shoulder_yaw_link",
        "left_shoulder_roll_link",
        (0.0, 0.00624, -0.1032),
        IDENTITY,
        Inertial(
            0.734,
            (0.010773, -0.002949, -0.072009),
            (0.716879, -0.0964829, -0.0679942, 0.687134),
            (0.00106187, 0.00103217, 0.000400661),
        ),
        Joint("left_shoulder_yaw_joint", Z, -2.618, 2.618, MOTOR_5020),
    ),
    Body(
        "left_elbow_link",
        "left_shoulder_yaw_link",
        (0.015783, 0.0, -0.080518),
        IDENTITY,
        Inertial(
            0.6,
            (0.064956, 0.004454, -0.010062),
            (0.541765, 0.636132, 0.388821, 0.388129),
            (0.000443035, 0.000421612, 0.000259353),
        ),
        Joint("left_elbow_joint", Y, -1.0472, 2.0944, MOTOR_5020),
    ),
    Body(
        "left_wrist_roll_link",
        "left_elbow_link",
        (0.1, 0.00188791, -0.01),
        IDENTITY,
        Inertial(
            0.085445,
            (0.0171394, 0.000537591, 4.8864e-07),
            (0.575338, 0.411667, -0.574906, 0.411094),
            (5.48211e-05, 4.96646e-05, 3.57798e-05),
        ),
        Joint("left_wrist_roll_joint", X, -1.97222, 1.97222, MOTOR_5020),
    ),
    Body(
        "left_wrist_pitch_link",
        "left_wrist_roll_link",
        (0.038, 0.0, 0.0),
        IDENTITY,
        Inertial(
            0.48405,
            (0.0229999, -0.00111685, -0.00111658),
            (0.249998, 0.661363, 0.293036, 0.643608),
            (0.000430353, 0.000429873, 0.000164648),
        ),
        Joint("left_wrist_pitch_joint", Y, -1.61443, 1.61443, MOTOR_4010),
    ),
    Body(
        "left_wrist_yaw_link",
        "left_wrist_pitch_link",
        (0.046, 0.0, 0.0),
        IDENTITY,
        Inertial(
            0.254576,
            (0.0708244, 0.000191745, 0.00161742),
            (0.510571, 0.526295, 0.468078, 0.493188),
            (0.000646113, 0.000559993, 0.000147566),
        ),
        Joint("left_wrist_yaw_joint", Z, -1.61443, 1.61443, MOTOR_4010),
    ),
    # Right arm.
    Body(
        "right_shoulder_pitch_link",
        "torso_link",
        (0.0039563, -0.10021, 0.24778),
        (0.990264, -0.139201, 1.38722e-05, 9.86868e-05),
        Inertial(
            0.718,
            (0.0, -0.035892, -0.011628),
            (0.68225, -0.326267, 0.0130458, 0.654152),
            (0.000465864, 0.000432842, 0.000406394),
        ),
        Joint("right_shoulder_pitch_joint", Y, -3.0892, 2.6704, MOTOR_5020),
    ),
    Body(
        "right_shoulder_roll_link",
        "right_shoulder_pitch_link",
        (0.0, -0.038, -0.013831),
        (0.990268, 0.139172, 0.0, 0.0),
        Inertial(
            0.643,
            (-0.000227, -0.00727, -0.063243),
            (0.712604, -0.00710317, -0.0196223, 0.701256),
            (0.000691311, 0.000618011, 0.000388977),
        ),
        Joint("right_shoulder_roll_joint", X, -2.2515, 1.5882, MOTOR_5020),
    ),
    Body(
        "right_shoulder_yaw_link",
        "right_shoulder_roll_link",
        (0.0, -0.00624, -0.1032),
        IDENTITY,
        Inertial(
            0.734,
            (0.010773, 0.002949, -0.072009),
            (0.687134, -0.0679942, -0.0964829, 0.716879),
            (0.00106187, 0.00103217, 0.000400661),
        ),
        Joint("right_shoulder_yaw_joint", Z, -2.618, 2.618, MOTOR_5020),
    ),
    Body(
        "right_elbow_link",
        "right_shoulder_yaw_link",
        (0.015783, 0.0, -0.080518),
        IDENTITY,
        Inertial(
            0.6,
            (0.064956, -0.004454, -0.010062),
            (0.388129, 0.388821, 0.636132, 0.541765),
            (0.000443035, 0.000421612, 0.000259353),
        ),
        Joint("right_elbow_joint", Y, -1.0472, 2.0944, MOTOR_5020),
    ),
    Body(
        "right_wrist_roll_link",
        "right_elbow_link",
        (0.1, -0.00188791, -0.01),
        IDENTITY,
        Inertial(
            0.085445,
            (0.0171394, -0.000537591, 4.8864e-07),
            (0.411667, 0.575338, -0.411094, 0.574906),
            (5.48211e-05, 4.96646e-05, 3.57798e-05),
        ),
        Joint("right_wrist_roll_joint", X, -1.97222, 1.97222, MOTOR_5020),
    ),
    Body(
        "right_wrist_pitch_link",
        "right_wrist_roll_link",
        (0.038, 0.0, 0.0),
        IDENTITY,
        Inertial(
            0.48405,
            (0.0229999, 0.00111685, -0.00111658),
            (0.643608, 0.293036, 0.661363, 0.249998),
            (0.000430353, 0.000429873, 0.000164648),
        ),
        Joint("right_wrist_pitch_joint", Y, -1.61443, 1.61443, MOTOR_4010),
    ),
    Body(
        "right_wrist_yaw_link",
        "right_wrist_pitch_link",
        (0.046, 0.0, 0.0),
        IDENTITY,
        Inertial(
            0.254576,
            (0.0708244, -0.000191745, 0.00161742),
            (0.493188, 0.468078, 0.526295, 0.510571),
            (0.000646113, 0.000559993, 0.000147566),
        ),
        Joint("right_wrist_yaw_joint", Z, -1.61443, 1.61443, MOTOR_4010),
    ),
)

BODY_NAMES: tuple[str, ...] = tuple(b.name for b in BODIES)
JOINTS: tuple[Joint, ...] = tuple(b.joint for b in BODIES if b.joint is not None)
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)
NUM_JOINTS = len(JOINTS)
"""29 actuated joints; with the floating base, nq = 36 and nv = 35."""
FOOT_BODIES: tuple[str, str] = ("left_ankle_roll_link", "right_ankle_roll_link")
"""The left and right foot: their geoms (sole spheres and the foot box) may touch the floor in a stance."""
TOTAL_MASS: float = sum(b.inertial.mass for b in BODIES)
"""[kg]"""


def joint(name: str) -> Joint:
    """The joint called ``name``; a ValueError lists the valid names otherwise."""
    for j in JOINTS:
        if j.name == name:
            return j
    raise ValueError(f"name: expected one of the G1 joints {', '.join(JOINT_NAMES)}; got {name!r}")


def body(name: str) -> Body:
    """The body called ``name``; a ValueError lists the valid names otherwise."""
    for b in BODIES:
        if b.name == name:
            return b
    raise ValueError(f"name: expected one of the G1 bodies {', '.join(BODY_NAMES)}; got {name!r}")


# -- PD gains and action scale -----------------------------------------------------------------------

NATURAL_FREQUENCY = 2.0 * math.pi * 10.0
"""Closed-loop natural frequency of every joint's PD loop, 10 Hz [rad/s]."""
DAMPING_RATIO = 2.0
"""Over-damped on purpose, as in mjlab: the loop must not ring when the policy changes its target."""
ACTION_SCALE_FACTOR = 0.25
"""The policy action is scaled by this fraction of effort / stiffness (mjlab's convention)."""


def stiffness(motor: Motor) -> float:
    """Proportional gain that puts the joint, seen as its armature alone, at the natural frequency.

    Returns:
        kp = armature * omega^2 [N m / rad].
    """
    return motor.armature * NATURAL_FREQUENCY**2


def damping(motor: Motor) -> float:
    """Derivative gain for the damping ratio at the natural frequency.

    Returns:
        kd = 2 * zeta * armature * omega [N m s / rad].
    """
    return 2.0 * DAMPING_RATIO * motor.armature * NATURAL_FREQUENCY


def action_scale(motor: Motor) -> float:
    """Joint-target offset for a unit action: 0.25 * effort / kp [rad]."""
    return ACTION_SCALE_FACTOR * motor.effort / stiffness(motor)


STIFFNESS: dict[str, float] = {j.name: stiffness(j.motor) for j in JOINTS}
"""kp per joint [N m / rad]."""
DAMPING: dict[str, float] = {j.name: damping(j.motor) for j in JOINTS}
"""kd per joint [N m s / rad]."""
ACTION_SCALE: dict[str, float] = {j.name: action_scale(j.motor) for j in JOINTS}
"""Action scale per joint [rad]."""


# -- Standing pose -----------------------------------------------------------------------------------

DEFAULT_JOINT_POS: dict[str, float] = {name: 0.0 for name in JOINT_NAMES} | {
    # mjlab's "knees bent" keyframe: a slight crouch with the arms relaxed forward and out.
    "left_hip_pitch_joint": -0.312,
    "right_hip_pitch_joint": -0.312,
    "left_knee_joint": 0.669,
    "right_knee_joint": 0.669,
    "left_ankle_pitch_joint": -0.363,
    "right_ankle_pitch_joint": -0.363,
    "left_elbow_joint": 0.6,
    "right_elbow_joint": 0.6,
    "left_shoulder_pitch_joint": 0.2,
    "right_shoulder_pitch_joint": 0.2,
    "left_shoulder_roll_joint": 0.2,
    "right_shoulder_roll_joint": -0.2,
}
"""The default standing pose [rad], every joint named, in joint order."""
