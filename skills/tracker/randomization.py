"""Domain randomisation of the tracking scene: friction, link masses, PD gains and pushes.

Friction, masses and gains are drawn once per environment when the environments are built, from the run's
seed, so a resumed run rebuilds exactly the same randomised models. Pushes are velocity kicks applied to
the base at random intervals during an episode.

Default ranges (BeyondMimic's, for the G1):

- floor-contact friction coefficient: uniform in [0.3, 1.6] (sliding friction of every robot geom);
- link masses: each body's mass and inertia scaled by a factor uniform in [0.9, 1.1];
- PD gains: each joint's stiffness and damping scaled by factors uniform in [0.9, 1.1];
- pushes: every 1 to 3 s, a base velocity change of up to 0.5 m/s in x and y, 0.2 m/s in z, 0.52 rad/s
  in roll and pitch and 0.78 rad/s in yaw.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.retarget.robot import g1_model

FloatArray = NDArray[np.float64]
Range = tuple[float, float]


@dataclass(frozen=True)
class DomainRandomizationConfig:
    """Attributes:
    enabled: Randomise at all.
    friction: Sliding friction coefficient range of the robot's geoms.
    mass_scale: Range of the per-body mass (and inertia) factor.
    gain_scale: Range of the per-joint stiffness and damping factors.
    push_interval_s: Range of the time between two pushes [s].
    push_lin_vel: Largest base velocity change in x, y, z [m/s].
    push_ang_vel: Largest base angular velocity change about x, y, z [rad/s].
    """

    enabled: bool = True
    friction: Range = (0.3, 1.6)
    mass_scale: Range = (0.9, 1.1)
    gain_scale: Range = (0.9, 1.1)
    push_interval_s: Range = (1.0, 3.0)
    push_lin_vel: tuple[float, float, float] = (0.5, 0.5, 0.2)
    push_ang_vel: tuple[float, float, float] = (0.52, 0.52, 0.78)

    def __post_init__(self) -> None:
        for name in ("friction", "mass_scale", "gain_scale", "push_interval_s"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name}: expected a range 0 <= low <= high, got ({lo}, {hi})")


def randomize_models(
    models: Sequence[mujoco.MjModel],
    base: mujoco.MjModel,
    rng: np.random.Generator,
    cfg: DomainRandomizationConfig,
) -> dict[str, FloatArray]:
    """Draw friction, masses and gains for each model, relative to ``base``; returns what was drawn."""
    n = len(models)
    robot = np.flatnonzero(base.geom_contype == g1_model.ROBOT_BIT)
    floor = np.flatnonzero(base.geom_contype == g1_model.WORLD_BIT)
    bodies = np.arange(1, base.nbody)
    friction = rng.uniform(*cfg.friction, size=n)
    mass = rng.uniform(*cfg.mass_scale, size=(n, bodies.size))
    kp = rng.uniform(*cfg.gain_scale, size=(n, base.nu))
    kd = rng.uniform(*cfg.gain_scale, size=(n, base.nu))
    if not cfg.enabled:
        return {"friction": np.full(n, np.nan), "mass_scale": np.ones_like(mass), "kp": np.ones_like(kp)}
    scratch = mujoco.MjData(base)
    for i, m in enumerate(models):
        # A robot-floor contact takes the friction of the robot geom, which outranks the floor in priority
        # (sim.tracking_model); the floor is still set to the low end of the range so that, at equal
        # priorities, MuJoCo's larger-of-the-two rule would pick the robot's value as well.
        m.geom_friction[floor, 0] = cfg.friction[0]
        m.geom_friction[robot, 0] = friction[i]
        m.body_mass[bodies] = base.body_mass[bodies] * mass[i]
        m.body_inertia[bodies] = base.body_inertia[bodies] * mass[i][:, None]
        # The compiler derives constants from the masses (subtree masses, hence subtree_com, and the
        # inverse weights at qpos0); without this they would still be the base model's.
        mujoco.mj_setConst(m, scratch)
        # Position actuator: force = kp * ctrl - kp * q - kd * qdot (gainprm[0], biasprm[1], biasprm[2]).
        m.actuator_gainprm[:, 0] = base.actuator_gainprm[:, 0] * kp[i]
        m.actuator_biasprm[:, 1] = base.actuator_biasprm[:, 1] * kp[i]
        m.actuator_biasprm[:, 2] = base.actuator_biasprm[:, 2] * kd[i]
    return {"friction": friction, "mass_scale": mass, "kp": kp, "kd": kd}


def push_intervals(
    rng: np.random.Generator, n: int, cfg: DomainRandomizationConfig, *, dt: float
) -> NDArray[np.int64]:
    """(n,) control steps until the next push."""
    lo, hi = cfg.push_interval_s
    return np.maximum(1, np.round(rng.uniform(lo, hi, size=n) / dt)).astype(np.int64)


def push_velocities(rng: np.random.Generator, n: int, cfg: DomainRandomizationConfig) -> FloatArray:
    """(n, 6) free-joint velocity changes: linear (world frame) then angular (base frame)."""
    lin = rng.uniform(-1.0, 1.0, size=(n, 3)) * np.asarray(cfg.push_lin_vel)
    ang = rng.uniform(-1.0, 1.0, size=(n, 3)) * np.asarray(cfg.push_ang_vel)
    return np.concatenate([lin, ang], axis=1)
