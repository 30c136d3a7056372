"""The Stage I motion-tracking environment: N simulated G1s following library clips, as an rsl-rl VecEnv.

One control step: the policy's actions become PD joint targets, every environment advances 4 physics
steps (200 Hz physics, 50 Hz control) on the thread pool of :class:`~.sim.BatchedSim`,
and the reward, terminations, resets and observations are then computed for the whole batch at once.

Episodes start at random clip times (reference state initialisation) drawn by the adaptive sampler, and
end on a failure (the paper's early terminations), at the end of the clip, or after 10 s. The last two are
time-outs: the value target bootstraps through them.

The reward handed to PPO is the per-step reward (tracking terms minus penalties, at most 5.0) times the
control period, as mjlab and BeyondMimic scale theirs; the logs report the unscaled per-step values.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from robostriker.mocap import rotations as rot
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills.tracker import observations as obs_mod
from robostriker.skills.tracker.randomization import (
    DomainRandomizationConfig,
    push_intervals,
    push_velocities,
    randomize_models,
)
from robostriker.skills.tracker.reference import HORIZON, ReferenceMotion, RobotState
from robostriker.skills.tracker.sampling import AdaptiveSampler, AdaptiveSamplingConfig
from robostriker.skills.tracker.sim import DECIMATION, BatchedSim, SceneConfig, tracking_model
from robostriker.skills.tracker.tracking import (
    ActionConfig,
    TerminationConfig,
    TrackingRewardConfig,
    body_indices,
    error_metrics,
    pd_targets,
    regularisation_penalty,
    reward_from_errors,
    terminations,
    torso_aligned_reference,
    tracking_errors,
)

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class TrackingEnvConfig:
    """Everything that defines the tracking environment.

    Attributes:
        num_envs: Environments stepped together.
        seed: Seed of start times, randomisation and pushes.
        threads: Physics threads (default: the CPUs this process may use).
        horizon: Future reference steps in the actor's observation.
        state_estimation: Whether the actor observes the global terms (the reference root position and
            orientation relative to the robot's, which need odometry and a drift-free heading); without,
            it sees proprioception and the reference only, while the critic keeps them
            (:mod:`~.observations`).
        reward: Tracking terms and penalty weights.
        termination: Early-termination thresholds and episode length.
        action: PD targets from actions (gains and scale from the robot constants).
        sampling: Adaptive start-time sampling.
        randomization: Friction, mass, gain and push randomisation.
        scene: Physics solver settings.
    """

    num_envs: int = 64
    seed: int = 0
    threads: int | None = None
    horizon: int = HORIZON
    state_estimation: bool = True
    reward: TrackingRewardConfig = field(default_factory=TrackingRewardConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    sampling: AdaptiveSamplingConfig = field(default_factory=AdaptiveSamplingConfig)
    randomization: DomainRandomizationConfig = field(default_factory=DomainRandomizationConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        return self.scene.timestep * DECIMATION


@dataclass
class EpisodeStats:
    """Episodes that ended during one :meth:`TrackingEnv.step`: one entry per ended episode."""

    env_ids: IntArray
    length: IntArray
    success: NDArray[np.bool_]
    clip: IntArray
    mean_reward: FloatArray
    tracking_return: FloatArray


def robot_state(sim: BatchedSim) -> RobotState:
    """The simulated robots as a :class:`RobotState` (velocities of the free joint in the world frame)."""
    s = sim.state
    return RobotState(
        root_pos=s.qpos[:, :3],
        root_quat=s.qpos[:, 3:7],
        joint_pos=s.qpos[:, 7:],
        joint_vel=s.qvel[:, 6:],
        body_pos_w=s.xpos,
        body_quat_w=s.xquat,
        body_lin_vel_w=s.lin_vel_w,
        body_ang_vel_w=s.ang_vel_w,
    )


def initial_state(ref: RobotState) -> tuple[FloatArray, FloatArray]:
    """(N, nq) positions and (N, nv) velocities that put the simulated G1s in the reference states
    (reference state initialisation; MuJoCo's free joint takes its angular velocity in the body frame)."""
    qpos = np.concatenate([ref.root_pos, ref.root_quat, ref.joint_pos], axis=1)
    ang_b = rot.rotate(rot.conj(ref.root_quat), ref.body_ang_vel_w[:, 0])
    qvel = np.concatenate([ref.body_lin_vel_w[:, 0], ang_b, ref.joint_vel], axis=1)
    return qpos, qvel


class TrackingEnv(VecEnv):
    """N G1 robots tracking the clips of a :class:`ReferenceMotion`.

    Args:
        reference: The clips, at the control rate.
        cfg: Environment configuration.
    """

    def __init__(self, reference: ReferenceMotion, cfg: TrackingEnvConfig = TrackingEnvConfig()) -> None:
        if not math.isclose(reference.fps, 1.0 / cfg.control_dt):
            raise ValueError(
                f"reference: expected clips at the control rate {1.0 / cfg.control_dt:g} Hz, "
                f"got {reference.fps:g}"
            )
        self.reference = reference
        self.env_cfg = cfg
        self.cfg = _jsonable(asdict(cfg))
        self.num_envs = cfg.num_envs
        self.num_actions = c.NUM_JOINTS
        self.max_episode_length = math.floor(cfg.termination.episode_length_s / cfg.control_dt + 1e-9)
        self.device = "cpu"
        self.episode_length_buf = torch.zeros(cfg.num_envs, dtype=torch.long)

        self.rng = np.random.default_rng(cfg.seed)
        self.sim = BatchedSim(cfg.num_envs, model=tracking_model(cfg.scene), threads=cfg.threads)
        self.randomization = randomize_models(
            self.sim.models, self.sim.base_model, self.rng, cfg.randomization
        )
        self.sampler = AdaptiveSampler(reference.lengths, fps=reference.fps, cfg=cfg.sampling)
        if tuple(reference.body_names) != tuple(c.BODY_NAMES):
            raise ValueError("reference: expected clips of the G1's 30 bodies in MuJoCo order")
        self.layout = obs_mod.layout(
            num_joints=c.NUM_JOINTS,
            num_bodies=len(c.BODY_NAMES),
            horizon=cfg.horizon,
            state_estimation=cfg.state_estimation,
        )
        self._default = np.asarray(cfg.action.default_joint_pos)
        self._extremities = body_indices(c.BODY_NAMES, cfg.termination.extremity_bodies)

        n = cfg.num_envs
        self.clip = np.zeros(n, dtype=np.int64)
        self.frame = np.zeros(n, dtype=np.int64)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.action = np.zeros((n, self.num_actions))
        self.prev_action = np.zeros((n, self.num_actions))
        self.push_countdown = np.zeros(n, dtype=np.int64)
        self.reward_sum = np.zeros(n)
        self.tracking_sum = np.zeros(n)
        self.last_terms: dict[str, FloatArray] = {}
        self.last_errors: dict[str, FloatArray] = {}
        self.ended = EpisodeStats(
            np.zeros(0, np.int64),
            np.zeros(0, np.int64),
            np.zeros(0, bool),
            np.zeros(0, np.int64),
            np.zeros(0),
            np.zeros(0),
        )
        self.reset_envs(np.arange(n))
        self._obs = self._observe()

    # VecEnv ------------------------------------------------------------------------------------------

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        cfg = self.env_cfg
        self.prev_action[:] = self.action
        self.action[:] = actions.detach().cpu().numpy().astype(np.float64)
        self.sim.step(pd_targets(self.action, cfg.action))
        self.sim.finish_gather()
        self.frame += 1
        self.step_count += 1
        # The push changes the MuJoCo velocities only, not the gathered batch state read below, so the
        # reward, terminations and observation of this step describe the state the action produced, and
        # the kick is first seen in the next step's observation, once the physics has integrated it. That
        # is intended: a push is an outside impulse that the robot's sensors only register through the
        # motion it causes, the transition that follows is where it acts, and the policy reacts one
        # control step (20 ms) later than in mjlab, whose push is visible in the same step's observation:
        # a slightly harder disturbance, not an easier one.
        self._push()

        state = robot_state(self.sim)
        ref = self.reference.state(self.clip, self.frame)
        relative = self.reference.relative(self.clip, self.frame)
        # The torso-aligned reference serves the reward (mjlab form) and the error metrics alike.
        aligned = torso_aligned_reference(state, ref)
        errors = tracking_errors(state, ref, form=cfg.reward.form, ref_relative=relative, aligned=aligned)
        reward, terms = reward_from_errors(errors, cfg.reward)
        penalty, pterms = regularisation_penalty(
            self.action,
            self.prev_action,
            state.joint_pos,
            cfg.reward,
            self_contacts=self.sim.state.self_contacts,
            ground_contacts=self.sim.state.ground_contacts,
        )
        reward = reward - penalty
        self.last_terms = {**terms, **{f"penalty_{k}": v for k, v in pterms.items()}}
        self.last_errors = error_metrics(state, ref, ref_relative=relative, aligned=aligned)
        failed = terminations(state, ref, cfg.termination, body_names=c.BODY_NAMES)["any"]
        # An environment whose physics blew up was reset by MuJoCo; its episode cannot go on.
        diverged = self.sim.state.diverged
        if diverged.any():
            logger.warning(
                "environments %s: the physics diverged; those episodes end as failures",
                np.flatnonzero(diverged).tolist(),
            )
            failed = failed | diverged
        timed_out = (self.step_count >= self.max_episode_length) | self.reference.at_end(
            self.clip, self.frame
        )
        timed_out &= ~failed
        done = failed | timed_out
        self.reward_sum += reward
        self.tracking_sum += sum(terms.values())

        self.sampler.record_failures(self.clip[failed], self.frame[failed])
        self.sampler.update()
        ids = np.flatnonzero(done)
        self.ended = EpisodeStats(
            env_ids=ids,
            length=self.step_count[ids].copy(),
            success=timed_out[ids].copy(),
            clip=self.clip[ids].copy(),
            mean_reward=self.reward_sum[ids] / np.maximum(self.step_count[ids], 1),
            tracking_return=self.tracking_sum[ids].copy(),
        )
        if ids.size:
            self.reset_envs(ids)
        self._obs = self._observe()
        self.episode_length_buf[:] = torch.from_numpy(self.step_count)
        extras = {"time_outs": torch.from_numpy(timed_out), "log": {}}
        rewards = torch.from_numpy((reward * cfg.control_dt).astype(np.float32))
        return self._obs, rewards, torch.from_numpy(done.astype(np.int64)), extras

    # Episodes ----------------------------------------------------------------------------------------

    def reset_envs(
        self, env_ids: IntArray, *, clip: IntArray | None = None, frame: IntArray | None = None
    ) -> None:
        """Start new episodes in ``env_ids`` at sampled (or the given) clip times."""
        env_ids = np.asarray(env_ids, dtype=np.int64)
        if clip is None or frame is None:
            clip, frame = self.sampler.sample(self.rng, env_ids.size)
        qpos, qvel = initial_state(self.reference.state(clip, frame))
        self.sim.set_state(env_ids, qpos, qvel)
        self.clip[env_ids] = clip
        self.frame[env_ids] = frame
        self.step_count[env_ids] = 0
        self.action[env_ids] = 0.0
        self.prev_action[env_ids] = 0.0
        self.reward_sum[env_ids] = 0.0
        self.tracking_sum[env_ids] = 0.0
        self.push_countdown[env_ids] = push_intervals(
            self.rng, env_ids.size, self.env_cfg.randomization, dt=self.env_cfg.control_dt
        )

    def restart(self, clip: IntArray, frame: IntArray) -> TensorDict:
        """Start every environment anew at the given clip times; returns the new observations."""
        self.reset_envs(np.arange(self.num_envs), clip=clip, frame=frame)
        self._obs = self._observe()
        self.episode_length_buf[:] = 0
        return self._obs

    def _push(self) -> None:
        dr = self.env_cfg.randomization
        if not dr.enabled:
            return
        self.push_countdown -= 1
        ids = np.flatnonzero(self.push_countdown <= 0)
        if not ids.size:
            return
        kicks = push_velocities(self.rng, ids.size, dr)
        for k, i in enumerate(ids):
            self.sim.datas[i].qvel[:6] += kicks[k]
        self.push_countdown[ids] = push_intervals(self.rng, ids.size, dr, dt=self.env_cfg.control_dt)

    # Observations and metrics ------------------------------------------------------------------------

    def _observe(self) -> TensorDict:
        s = self.sim.state
        state = robot_state(self.sim)
        window = self.reference.window(self.clip, self.frame, steps=self.env_cfg.horizon)
        actor = obs_mod.actor_terms(
            root_quat=state.root_quat,
            base_ang_vel_b=s.qvel[:, 3:6],
            joint_pos=state.joint_pos,
            joint_vel=state.joint_vel,
            root_pos=state.root_pos,
            default_joint_pos=self._default,
            ref=window,
            prev_action=self.action,
        )
        extra = obs_mod.privileged_terms(
            state,
            foot_contact=s.foot_contact,
            self_contacts=s.self_contacts,
            ground_contacts=s.ground_contacts,
        )
        a = obs_mod.assemble(actor, self.layout.actor)
        cr = obs_mod.assemble({**actor, **extra}, self.layout.critic)
        return TensorDict(
            {"actor": torch.from_numpy(a), "critic": torch.from_numpy(cr)}, batch_size=[self.num_envs]
        )

    # Checkpoints -------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything that decides the future of the run, for exact resumption."""
        return {
            "rng": self.rng.bit_generator.state,
            "clip": self.clip.copy(),
            "frame": self.frame.copy(),
            "step_count": self.step_count.copy(),
            "action": self.action.copy(),
            "prev_action": self.prev_action.copy(),
            "push_countdown": self.push_countdown.copy(),
            "reward_sum": self.reward_sum.copy(),
            "tracking_sum": self.tracking_sum.copy(),
            "sampler": self.sampler.state_dict(),
            "sim": self.sim.snapshot(),
            "obs": {k: v.clone() for k, v in self._obs.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["clip"].shape != self.clip.shape:
            raise ValueError(
                f"state: expected a checkpoint of {self.num_envs} environments, got {state['clip'].shape[0]}"
            )
        self.rng.bit_generator.state = state["rng"]
        for name in (
            "clip",
            "frame",
            "step_count",
            "action",
            "prev_action",
            "push_countdown",
            "reward_sum",
            "tracking_sum",
        ):
            getattr(self, name)[:] = state[name]
        self.sampler.load_state_dict(state["sampler"])
        self.sim.restore(state["sim"])
        self._obs = TensorDict(dict(state["obs"]), batch_size=[self.num_envs])
        self.episode_length_buf[:] = torch.from_numpy(self.step_count)

    def close(self) -> None:
        self.sim.close()


def _jsonable(value: Any) -> Any:
    """Config dicts with tuples as lists, so they can be written as JSON or TOML."""
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    return value
