"""The boxing arena's MuJoCo scene: two G1s on one floor, each under its own name prefix.

Both robots are the project's G1 (:func:`robostriker.retarget.robot.g1_model.build_spec`), attached to the
floor scene under the prefixes :data:`RED` and :data:`BLUE`, so the red robot's joints are
``red_left_hip_pitch_joint`` and so on, in the official MuJoCo order for each robot. Collisions are the
G1's own: every robot geom collides with the floor, with the other robot's geoms (fists, forearms and
torso included) and with its own non-adjacent geoms; the solver settings and contact dimensions are the
tracking scene's (:func:`robostriker.skills.tracker.sim.apply_scene_settings`).

:class:`RobotSlices` says where each robot lives in the joint model's arrays, so that one robot's state
reads like the single-robot tracking state.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.retarget.robot import g1_constants as c
from robostriker.retarget.robot import g1_model
from robostriker.skills.tracker.sim import SceneConfig, apply_scene_settings

RED = "red_"
BLUE = "blue_"
PREFIXES = (RED, BLUE)

#: The body whose contacts count as the torso being hit (its geoms: torso and head).
TORSO_BODY = "torso_link"
#: The bodies whose contacts count as a fist's (left, right): the hands.
FIST_BODIES = ("left_wrist_yaw_link", "right_wrist_yaw_link")

IntArray = NDArray[np.int64]


def arena_spec(*, hold_blue: bool = False) -> mujoco.MjSpec:
    """The two-robot scene as an editable spec: the G1 floor scene with its robot replaced by two.

    Args:
        hold_blue: Weld the blue robot's pelvis to the world, standing at the origin facing +x: the
            stationary opponent of the warm-up, whose body still collides and registers forces.
    """
    spec = g1_model.build_scene_spec()
    spec.modelname = "g1_boxing_arena"
    spec.delete(spec.body(c.BODY_NAMES[0]))
    # Keyframes of the single robot would not fit the two-robot state.
    for key in list(spec.keys):
        spec.delete(key)
    for prefix in PREFIXES:
        child = g1_model.build_spec()
        for key in list(child.keys):
            child.delete(key)
        pelvis = child.body(c.BODY_NAMES[0])
        # The reference configuration (qpos0) is the standing pose: the weld holds the body there.
        pelvis.pos = [0.0, 0.0, g1_model.standing_base_height()]
        frame = spec.worldbody.add_frame()
        frame.attach_body(pelvis, prefix, "")
    if hold_blue:
        weld = spec.add_equality()
        weld.name = "hold_blue"
        weld.type = mujoco.mjtEq.mjEQ_WELD
        weld.objtype = mujoco.mjtObj.mjOBJ_BODY
        weld.name1 = BLUE + c.BODY_NAMES[0]
        weld.name2 = "world"
        weld.solref = [0.005, 1.0]
    return spec


def arena_model(scene: SceneConfig | None = None, *, hold_blue: bool = False) -> mujoco.MjModel:
    """The compiled arena with the tracking solver settings (or ``scene``'s); see :func:`arena_spec`."""
    return apply_scene_settings(arena_spec(hold_blue=hold_blue).compile(), scene or SceneConfig())


@dataclass(frozen=True)
class RobotSlices:
    """Where one robot of the arena lives in the model's arrays.

    Attributes:
        prefix: Its name prefix.
        qpos: (7 + 29,) qpos addresses: free joint (position, wxyz quaternion), then the joints in the
            official order.
        qvel: (6 + 29,) qvel addresses in the same order.
        ctrl: (29,) actuator indices in the official joint order.
        bodies: (30,) body ids in the G1's MuJoCo body order (:data:`g1_constants.BODY_NAMES`).
        torso: Body id of its torso.
        fists: (2,) body ids of its left and right hand.
    """

    prefix: str
    qpos: IntArray
    qvel: IntArray
    ctrl: IntArray
    bodies: IntArray
    torso: int
    fists: IntArray


def robot_slices(model: mujoco.MjModel, prefix: str) -> RobotSlices:
    """The :class:`RobotSlices` of the robot named by ``prefix``.

    Raises:
        ValueError: No robot with that prefix in ``model`` (the message lists the valid ones).
    """
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + g1_model.FREE_JOINT)
    if root < 0:
        raise ValueError(f"prefix: expected one of {', '.join(PREFIXES)}, got {prefix!r}")
    qpos = [int(model.jnt_qposadr[root]) + k for k in range(7)]
    qvel = [int(model.jnt_dofadr[root]) + k for k in range(6)]
    ctrl = []
    for name in c.JOINT_NAMES:
        j = model.joint(prefix + name).id
        qpos.append(int(model.jnt_qposadr[j]))
        qvel.append(int(model.jnt_dofadr[j]))
        ctrl.append(model.actuator(prefix + name).id)
    bodies = np.asarray([model.body(prefix + b).id for b in c.BODY_NAMES], dtype=np.int64)
    return RobotSlices(
        prefix=prefix,
        qpos=np.asarray(qpos, dtype=np.int64),
        qvel=np.asarray(qvel, dtype=np.int64),
        ctrl=np.asarray(ctrl, dtype=np.int64),
        bodies=bodies,
        torso=model.body(prefix + TORSO_BODY).id,
        fists=np.asarray([model.body(prefix + b).id for b in FIST_BODIES], dtype=np.int64),
    )
