"""The warm-up environment: the red G1 learns to approach and strike the standing blue one (rsl-rl VecEnv).

The learner acts through the frozen Stage II model with a **residual** over its prior: the policy's
action ``dz`` (``latent_dim`` values) gives the code ``z = normalise(dz + z_p)``, ``z_p`` the prior's mode
at the robot's proprioception, normalised (:func:`residual_code`), and the decoder turns ``z`` into joint
targets. (``joint_space=True`` is the 29-DoF baseline: the action is the joint action itself.) The
opponent stands still and registers every contact: either welded standing at the centre of the ring
(``opponent="held"``, :func:`~robostriker.strategy.arena.scene.arena_spec`) or free and balancing on its
own with the Stage II prior's standing skill (``opponent="prior"``: each step it plays the prior's mode at
its own proprioception, decoded). A welded opponent is a wall the learner can lean on; a free one falls
when shoved, and its fall ends the bout as a time-out (neither a loss nor a win for the learner). A share
of the episodes starts the learner mid-motion, in a state of the skills' library release (:mod:`~.starts`,
``reference_start_share``).

Observations: the goal observation ``s_goal`` (12) then the proprioception (93), for the actor and the
critic alike. Reward per step: ``lambda (w_task r_task + w_style r_style) + (1 - lambda) r_style``, times
the control period as in the tracker, with ``r_task`` the task reward of :mod:`~.rewards` and ``r_style``
the discriminator's (:mod:`~.amp`). ``lambda``, set by the trainer (:meth:`LearnerEnv.set_task_share`),
phases the task in after a style-only start. :class:`LearnerEnv` is what this environment and the
self-play one share: the learner's actions, observations, style reward, episode ends and state. An
episode ends when the red robot goes down or leaves the ring (a failure), or at the time limit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from robostriker.skills.latent.model import LatentSkillModel, normalise
from robostriker.skills.tracker.reference import ReferenceMotion
from robostriker.strategy.arena.arena import GOAL_DIM, Arena, ArenaConfig, EndedBouts
from robostriker.strategy.warmup.amp import AmpDiscriminator, amp_observation
from robostriker.strategy.warmup.rewards import StrikeState, TaskRewardConfig, task_reward
from robostriker.strategy.warmup.starts import reference_starts

#: The warm-up opponent's ways of standing (:attr:`WarmupEnvConfig.opponent`).
OPPONENTS = ("held", "prior")


@dataclass(frozen=True)
class WarmupEnvConfig:
    """Attributes:
    arena: The arenas (``bout_s`` is the episode length).
    task: The task reward's weights and parameters.
    task_weight, style_weight: ``w_task`` and ``w_style`` (the paper's 0.8 and 0.2).
    joint_space: The 29-DoF baseline: act on joint actions instead of latent residuals.
    reference_start_share: Share of episodes whose learner starts in a random state of the skills'
        library release instead of standing (:mod:`~.starts`; evaluation bouts always start standing).
    opponent: How the opponent stands: ``"held"`` (welded at the pelvis) or ``"prior"`` (free, balanced
        by the Stage II prior's mode; see the module docstring).
    """

    arena: ArenaConfig = field(default_factory=lambda: ArenaConfig(bout_s=10.0, start_distance=(1.0, 2.5)))
    task: TaskRewardConfig = field(default_factory=TaskRewardConfig)
    task_weight: float = 0.8
    style_weight: float = 0.2
    joint_space: bool = False
    reference_start_share: float = 0.5
    opponent: str = "held"

    def __post_init__(self) -> None:
        if self.opponent not in OPPONENTS:
            raise ValueError(f"opponent: expected one of {', '.join(OPPONENTS)}, got {self.opponent!r}")
        if not 0.0 <= self.reference_start_share <= 1.0:
            raise ValueError(
                f"reference_start_share: expected a share in [0, 1], got {self.reference_start_share}"
            )


def residual_code(skills: LatentSkillModel, proprio: torch.Tensor, dz: torch.Tensor) -> torch.Tensor:
    """(N, d) the code a residual ``dz`` plays: ``normalise(dz + normalise(z_p))``, ``z_p`` the prior's
    mode at ``proprio``.

    The prior's mode is put on the unit sphere first because its length means nothing to the decoder
    and is whatever the Gaussian prior learnt (about 10 in the Stage II benchmark's student): added to
    the raw mode, the same ``dz`` would turn the code by an angle that depends on that length, and the
    skills the policy must reach (60-100 degrees from standing there) would need residuals ten times
    larger. On the sphere a residual of norm 1 turns the code by 45 degrees whatever the model.
    """
    return normalise(dz.float() + normalise(skills.prior_dist(proprio).mode()))


def decode_actions(
    skills: LatentSkillModel | None, proprio: torch.Tensor, actions: torch.Tensor, *, joint_space: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 29) joint actions from a learner's (N, d) actions, and the (N, d) codes it played: a residual
    over the prior's mode at ``proprio``, normalised and decoded, or (``joint_space``) the joint actions
    themselves."""
    if joint_space:
        a = actions.detach().double().numpy()
        return a, a.astype(np.float32)
    if skills is None:
        raise ValueError("skills: expected a Stage II model for latent actions, got None")
    with torch.inference_mode():
        z = residual_code(skills, proprio, actions.detach())
        return skills.decode(proprio, z).double().numpy(), z.numpy()


def blended_reward(
    r_task: np.ndarray, r_style: np.ndarray, *, share: float, task_weight: float, style_weight: float
) -> np.ndarray:
    """``lambda (w_task r_task + w_style r_style) + (1 - lambda) r_style``, ``lambda`` = ``share``."""
    return share * (task_weight * r_task + style_weight * r_style) + (1.0 - share) * r_style


class LearnerEnv(VecEnv):
    """The red robot of N arenas as an rsl-rl ``VecEnv``: what the warm-up and self-play environments share.

    It decodes the learner's actions (:func:`decode_actions`), observes ``s_goal`` and the
    proprioception, scores the style of each step's transition with the AMP discriminator, and ends,
    restarts and counts episodes; a subclass adds the opponent and the task reward.

    Args:
        skills: The learner's Stage II model (its decoder and prior; needed unless ``joint_space``).
        discriminator: The AMP discriminator whose score is the style reward (trained by the trainer).
        arena: The arenas.
        joint_space: Act on joint actions instead of latent residuals.
        hold_blue: Weld the blue robot standing (the warm-up's opponent).
        task_share: The reward schedule's starting ``lambda``.
    """

    def __init__(
        self,
        skills: LatentSkillModel | None,
        discriminator: AmpDiscriminator,
        *,
        arena: ArenaConfig,
        joint_space: bool,
        hold_blue: bool,
        task_share: float,
    ) -> None:
        if skills is None and not joint_space:
            raise ValueError("skills: expected a Stage II model for latent actions, got None")
        self.skills = skills
        self.discriminator = discriminator
        self.joint_space = joint_space
        self.arena = Arena(arena, skills=skills, hold_blue=hold_blue, auto_reset=False)
        self.num_envs = arena.num_arenas
        self.num_actions = 29 if joint_space or skills is None else skills.cfg.latent_dim
        self.max_episode_length = self.arena.max_steps
        self.device = "cpu"
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.control_dt = arena.control_dt
        self.task_share = task_share
        self._on_reset(np.arange(self.num_envs))
        self._amp_prev = self._amp_now()
        #: The last step's AMP transitions of the red robot, (N, 122), for the discriminator's fake data.
        self.last_transitions = np.zeros((self.num_envs, 2 * self._amp_prev.shape[1]), dtype=np.float32)
        self.last_terms: dict[str, np.ndarray] = {}
        self.last_ended = self.arena.ended
        self._obs = self._observe()

    def set_task_share(self, share: float) -> None:
        """``lambda`` of the reward schedule, in [0, 1]."""
        self.task_share = float(min(max(share, 0.0), 1.0))

    def _amp_now(self) -> np.ndarray:
        s = self.arena.sim.state
        return amp_observation(s.qpos[:, 0, 7:], s.qvel[:, 0, 6:], s.qvel[:, 0, 3:6])

    def _both_obs(self) -> np.ndarray:
        """(N, 2, 12 + 93) each robot's goal observation and proprioception."""
        return np.concatenate((self.arena.goal(), self.arena.proprio()), axis=-1)

    def _observe(self) -> TensorDict:
        t = torch.from_numpy(self._both_obs()[:, 0])
        return TensorDict({"actor": t, "critic": t.clone()}, batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        return self._obs

    def _learner_joints(self, actions: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2, 29) joint actions with the red robot's decoded from ``actions`` (the blue's zero), and
        the (N, d) codes it played."""
        joint = np.zeros((self.num_envs, 2, 29))
        joint[:, 0], codes = decode_actions(
            self.skills, self._obs["actor"][:, GOAL_DIM:], actions, joint_space=self.joint_space
        )
        return joint, codes

    def _style_reward(self) -> np.ndarray:
        """(N,) the discriminator's style reward of the step just taken (also kept as its transitions)."""
        self.last_transitions = np.concatenate((self._amp_prev, self._amp_now()), axis=-1)
        return self.discriminator.reward(torch.from_numpy(self.last_transitions)).double().numpy()

    def _finish_step(
        self, ended: EndedBouts, reward: np.ndarray, decided: np.ndarray, terms: dict[str, np.ndarray]
    ) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """Restart the ended bouts and return rsl-rl's step tuple: a bout of ``ended`` that ``decided``
        marks is a termination, any other a time-out; the reward is per second, times the control
        period as in the tracker."""
        n = self.num_envs
        failed = np.zeros(n, dtype=bool)
        timed_out = np.zeros(n, dtype=bool)
        failed[ended.arena[decided]] = True
        timed_out[ended.arena[~decided]] = True
        self.arena.reset(ended.arena)
        self._on_reset(ended.arena)
        # A restarted episode's first transition starts from its own first frame.
        self._amp_prev = self._amp_now()
        self.last_terms = terms
        self._obs = self._observe()
        self.episode_length_buf[:] = torch.from_numpy(self.arena.steps)
        extras = {"time_outs": torch.from_numpy(timed_out), "log": {}}
        rewards = torch.from_numpy((reward * self.control_dt).astype(np.float32))
        return self._obs, rewards, torch.from_numpy((failed | timed_out).astype(np.int64)), extras

    def _on_reset(self, arenas: np.ndarray) -> None:
        """Called with the arenas just restarted, before they are observed."""

    def state_dict(self) -> dict[str, Any]:
        return {
            "arena": self.arena.state_dict(),
            "amp_prev": self._amp_prev.copy(),
            "task_share": self.task_share,
            "obs": {k: v.clone() for k, v in self._obs.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.arena.load_state_dict(state["arena"])
        self._amp_prev = state["amp_prev"].copy()
        self.task_share = float(state["task_share"])
        self._obs = TensorDict(dict(state["obs"]), batch_size=[self.num_envs])
        self.episode_length_buf[:] = torch.from_numpy(self.arena.steps)

    def close(self) -> None:
        self.arena.close()


class WarmupEnv(LearnerEnv):
    """N arenas, the red robot learning against the standing blue one (see the module docstring).

    Args:
        skills: The Stage II model (its decoder and prior; needed unless ``cfg.joint_space``).
        discriminator: The AMP discriminator whose score is the style reward (trained by the trainer).
        cfg: The environment.
        reference: The release whose states start ``cfg.reference_start_share`` of the episodes; without
            one every episode starts standing.
        opponent_skills: The Stage II model whose prior balances a free opponent (``cfg.opponent ==
            "prior"``; default ``skills``, which the 29-DoF baseline does not have).
    """

    def __init__(
        self,
        skills: LatentSkillModel | None,
        discriminator: AmpDiscriminator,
        cfg: WarmupEnvConfig = WarmupEnvConfig(),
        *,
        reference: ReferenceMotion | None = None,
        opponent_skills: LatentSkillModel | None = None,
    ) -> None:
        self.env_cfg = cfg
        self.reference = reference
        self.opponent_skills = opponent_skills if opponent_skills is not None else skills
        if cfg.opponent == "prior" and self.opponent_skills is None:
            raise ValueError('opponent_skills: expected a Stage II model for opponent="prior", got None')
        self.last_distance = np.zeros(cfg.arena.num_arenas)
        self.cfg = asdict(cfg)
        super().__init__(
            skills,
            discriminator,
            arena=cfg.arena,
            joint_space=cfg.joint_space,
            hold_blue=cfg.opponent == "held",
            task_share=0.0,
        )

    def _opponent_joints(self) -> np.ndarray:
        """(N, 29) a free opponent's joint actions: the prior's mode at its proprioception, decoded."""
        proprio = torch.from_numpy(self.arena.proprio()[:, 1])
        still = torch.zeros(self.num_envs, self.opponent_skills.cfg.latent_dim)  # type: ignore[union-attr]
        joint, _ = decode_actions(self.opponent_skills, proprio, still, joint_space=False)
        return joint

    def _on_reset(self, arenas: np.ndarray) -> None:
        """Start a share of the restarted learners in release states (:mod:`~.starts`)."""
        share = self.env_cfg.reference_start_share
        if self.reference is None or share <= 0.0 or not arenas.size:
            return
        # The arena's own generator draws these too, so a resumed run restarts exactly as the original.
        rng = self.arena.rng
        pick = np.asarray(arenas)[rng.uniform(size=arenas.size) < share]
        if not pick.size:
            return
        s = self.arena.sim.state
        qpos, qvel = s.qpos[pick].copy(), s.qvel[pick].copy()
        qpos[:, 0], qvel[:, 0] = reference_starts(self.reference, rng, qpos[:, 0])
        self.arena.sim.set_state(pick, qpos, qvel)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        joint, _ = self._learner_joints(actions)
        if self.env_cfg.opponent == "prior":
            joint[:, 1] = self._opponent_joints()
        ended = self.arena.step(joint)
        self.last_ended = ended
        # The arena does not restart ended bouts by itself here, so this is the state every step produced,
        # the last step of an ended episode included.
        strike = StrikeState.of_robot(self.arena.sim.state, 0)
        r_task, terms = task_reward(strike, self.env_cfg.task)
        #: (N,) each learner's horizontal distance to the opponent's torso after the step [m].
        self.last_distance = np.linalg.norm(strike.target_pos_w[:, :2] - strike.root_pos_w[:, :2], axis=-1)
        r_style = self._style_reward()
        cfg = self.env_cfg
        reward = blended_reward(
            r_task, r_style, share=self.task_share, task_weight=cfg.task_weight, style_weight=cfg.style_weight
        )
        red_lost = ended.down[:, 0] | ended.out[:, 0]
        return self._finish_step(ended, reward, red_lost, {**terms, "style": r_style, "task": r_task})
