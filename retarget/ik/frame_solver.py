"""What the two IK backends share: their constructor, their stopping tolerances and their result.

:class:`~.mink_solver.MinkRetargeter` and :class:`~.placo_solver.PlacoRetargeter` solve the same
problem frame by frame, so they take the same arguments (:class:`SolverOptions`), check them here once,
and return the same :class:`IKResult`. Each backend builds its own tasks and limits from the checked
:class:`SolverProblem` in :meth:`FrameRetargeter._build`.
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NotRequired, TypedDict, Unpack

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.retarget.config import SolverConfig, TaskWeight
from robostriker.retarget.ik.targets import TargetSet

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: A geom found this deep inside another (or the floor) at the start of a step makes the solver check the
#: step's push out with one more iteration [m].
VIOLATION_TOL = 2e-4

#: A held target farther than this from its hold after a step makes the solver take another step [m].
HOLD_TOL = 1e-4

#: An overlap or hold error that a step shrank to less than this fraction of its previous value is still
#: making headway, and worth another step.
PROGRESS = 0.7


@dataclass(frozen=True)
class IKResult:
    """The solved trajectory.

    Attributes:
        qpos: (T, nq) configurations (free-joint position, wxyz quaternion, then joint angles).
        iterations: (T,) IK iterations spent on each frame.
        solve_time: Wall time of the IK loop [s].
        relaxed_steps: QP steps whose pushes out of contact were shrunk to keep the QP feasible.
        unheld_steps: QP steps that could not hold a held target exactly and weighted it instead.
    """

    qpos: FloatArray
    iterations: NDArray[np.int64]
    solve_time: float
    relaxed_steps: int = 0
    unheld_steps: int = 0


class SolverOptions(TypedDict):
    """The keyword arguments of both backends' constructors.

    Attributes:
        weights: Target name -> IK weights (targets without weights are ignored).
        frame: Target name -> robot frame reference.
        config: Solver settings.
        velocity_limits: Joint name -> official velocity limit [rad/s].
        frame_period: Time between the frames that will be solved [s].
        collision_groups: Pairs of body-name lists whose geoms must not interpenetrate (default none).
        collision_pairs: Explicit pairs of geom names that must not interpenetrate (default none).
        floor_geom: Name of the floor geom (default ``"floor"``).
        posture_target: (nq,) configuration of the weak posture task (default: the model's qpos0).
        floor_pairs_geoms: Geoms kept above the floor (default: every collision geom).
    """

    weights: Mapping[str, TaskWeight]
    frame: Mapping[str, str]
    config: SolverConfig
    velocity_limits: Mapping[str, float]
    frame_period: float
    collision_groups: NotRequired[Sequence[tuple[Sequence[str], Sequence[str]]]]
    collision_pairs: NotRequired[Sequence[tuple[str, str]]]
    floor_geom: NotRequired[str]
    posture_target: NotRequired[FloatArray | None]
    floor_pairs_geoms: NotRequired[Sequence[str] | None]


@dataclass(frozen=True)
class SolverProblem:
    """:class:`SolverOptions` with their defaults filled in, for :meth:`FrameRetargeter._build`."""

    weights: Mapping[str, TaskWeight]
    frame: Mapping[str, str]
    velocity_limits: Mapping[str, float]
    collision_groups: Sequence[tuple[Sequence[str], Sequence[str]]] = ()
    collision_pairs: Sequence[tuple[str, str]] = ()
    floor_geom: str = "floor"
    posture_target: FloatArray | None = None
    floor_pairs_geoms: Sequence[str] | None = None


class FrameRetargeter(ABC):
    """A frame-by-frame IK solver of a :class:`~.targets.TargetSet` (see the two backends).

    Attributes:
        model: The robot model the configurations belong to.
        config: Solver settings.
        frame_period: Time between the frames solved [s].
        names: The targets with a positive cost and a frame, in the order of the weights.
        position_cost, orientation_cost: (K,) costs of those targets [1/m], [1/rad].
    """

    def __init__(self, model: mujoco.MjModel, **options: Unpack[SolverOptions]) -> None:
        config, frame_period = options["config"], options["frame_period"]
        if not frame_period > 0:
            raise ValueError(f"frame_period: expected a positive period [s], got {frame_period}")
        scale = config.velocity_limit_scale
        if not 0 < scale <= 1:
            raise ValueError(f"config.velocity_limit_scale: expected a value in (0, 1], got {scale}")
        if config.max_iters < 1 or config.first_frame_iters < 1:
            raise ValueError(
                f"config.max_iters, config.first_frame_iters: expected at least 1, got {config.max_iters} and"
                f" {config.first_frame_iters}"
            )
        weights, frame = options["weights"], options["frame"]
        self.model = model
        self.config = config
        self.frame_period = frame_period
        self.names = [n for n, w in weights.items() if n in frame and (w.position > 0 or w.orientation > 0)]
        if not self.names:
            raise ValueError(
                f"weights: no target has a positive cost and a frame; frames: {', '.join(frame)}"
            )
        self.position_cost = np.asarray([max(weights[n].position, 0.0) for n in self.names])
        self.orientation_cost = np.asarray([max(weights[n].orientation, 0.0) for n in self.names])
        self._counts = {"relaxed": 0, "unheld": 0}
        problem = SolverProblem(
            weights=weights,
            frame=frame,
            velocity_limits=options["velocity_limits"],
            collision_groups=options.get("collision_groups", ()),
            collision_pairs=options.get("collision_pairs", ()),
            floor_geom=options.get("floor_geom", "floor"),
            posture_target=options.get("posture_target"),
            floor_pairs_geoms=options.get("floor_pairs_geoms"),
        )
        self._build(problem)

    @abstractmethod
    def _build(self, problem: SolverProblem) -> None:
        """Build the backend's tasks and limits (called once, at the end of the constructor)."""

    def solve(
        self,
        targets: TargetSet,
        *,
        q_init: FloatArray,
        cost_scale: Mapping[str, FloatArray] | None = None,
        reference: FloatArray | None = None,
    ) -> IKResult:
        """Solve every frame, warm-started from the previous one, or from a reference.

        Args:
            targets: The per-frame targets.
            q_init: (nq,) configuration to start the first frame from (ignored with a ``reference``).
            cost_scale: Target name -> (T,) factor on that target's weights; ``inf`` holds the target
                exactly at that frame (used for locked stance soles).
            reference: (T, nq) configurations for the smoothing pass (a first pass's solution,
                Gaussian-smoothed: see :func:`~.pipeline.solve_smoothed`): each frame starts at its
                reference and ``smooth_cost`` pulls its joints there. Without one, frames start at the
                constant-velocity prediction and no smoothness row pulls.

        Returns:
            The trajectory, in MuJoCo's layout.
        """
        frames = self._prepare(targets, dict(cost_scale or {}))
        self._check_reference(reference, frames)
        ref = None if reference is None else self._to_solver(np.asarray(reference, dtype=np.float64))
        q = np.empty((frames, self._solver_nq))
        iters = np.empty(frames, dtype=np.int64)
        self._start(np.asarray(q_init, dtype=np.float64))
        self._counts = {"relaxed": 0, "unheld": 0}
        start = time.perf_counter()
        for t in range(frames):
            prev = q[t - 1].copy() if t else None
            # The first frame starts from the rest pose, far from any held pose: it is solved with weights
            # only, and without a velocity band (no previous frame to anchor it).
            self._set_frame(t, held=t > 0)
            self._set_anchor(prev)
            if prev is None:
                self._set_prediction(None if ref is None else ref[0])
                if ref is not None:
                    self._set_state(ref[0])
                iters[t] = self._iterate(self.config.first_frame_iters)
            elif ref is not None:
                # The smoothing pass: start at the reference, which the joints are pulled towards.
                self._set_prediction(ref[t])
                self._set_state(ref[t])
                iters[t] = self._iterate(self.config.max_iters, fallback=prev)
            elif self.config.extrapolate and t >= 2:
                # The constant-velocity prediction: at mocap rates the motion between frames is smooth, so
                # the first QP step starts much closer to the solution from there.
                self._set_state(self._extrapolate(q[t - 2], prev))
                iters[t] = self._iterate(self.config.max_iters, fallback=prev)
            else:
                iters[t] = self._iterate(self.config.max_iters)
            q[t] = self._frame_solution(prev)
        return self._result(self._to_mujoco(q), iters, time.perf_counter() - start, label=self.label)

    # -- What each backend supplies to the frame loop of :meth:`solve` -------------------------------------

    #: The backend's name in log lines.
    label: str = "IK"

    @property
    @abstractmethod
    def _solver_nq(self) -> int:
        """Size of a configuration in the backend's own layout."""

    @abstractmethod
    def _prepare(self, targets: TargetSet, cost_scale: dict[str, FloatArray]) -> int:
        """Pack the targets and their weights for the frame loop; the number of frames."""

    @abstractmethod
    def _set_frame(self, t: int, *, held: bool) -> None:
        """Set frame ``t``'s targets, holding those its weights hold where ``held``."""

    @abstractmethod
    def _set_anchor(self, prev: FloatArray | None) -> None:
        """Anchor the velocity band (and the swept collision check) at the previous frame's solution."""

    @abstractmethod
    def _set_prediction(self, qpos: FloatArray | None) -> None:
        """Set the configuration the smoothness cost pulls towards (None: posture only)."""

    @abstractmethod
    def _set_state(self, q: FloatArray) -> None:
        """Move the solver's configuration to ``q``."""

    @abstractmethod
    def _start(self, q_init: FloatArray) -> None:
        """Start the solve at ``q_init`` (MuJoCo's layout)."""

    @abstractmethod
    def _iterate(self, max_iters: int, *, fallback: FloatArray | None = None) -> int:
        """Iterate the current frame to convergence (at most ``max_iters`` steps); the steps taken."""

    @abstractmethod
    def _extrapolate(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """``q1`` moved on by the step from ``q0`` to ``q1``."""

    @abstractmethod
    def _frame_solution(self, prev: FloatArray | None) -> FloatArray:
        """The current frame's solution, which the next frame starts from."""

    def _to_solver(self, qpos: FloatArray) -> FloatArray:
        """MuJoCo configurations in the backend's layout (the same, unless overridden)."""
        return qpos

    def _to_mujoco(self, q: FloatArray) -> FloatArray:
        """The inverse of :meth:`_to_solver`."""
        return q

    def _check_reference(self, reference: FloatArray | None, frames: int) -> None:
        """Raise unless ``reference`` is None or one configuration per frame."""
        if reference is not None and reference.shape != (frames, self.model.nq):
            raise ValueError(
                f"reference: expected one configuration per frame, ({frames}, {self.model.nq}), "
                f"got {reference.shape}"
            )

    def _result(self, qpos: FloatArray, iters: NDArray[np.int64], elapsed: float, *, label: str) -> IKResult:
        """The solve's result, with its relaxation counts logged under ``label`` (the backend)."""
        if self._counts["relaxed"] or self._counts["unheld"]:
            logger.info(
                "%s: %d QP steps could not hold a locked target and %d shrank their pushes out of contact",
                label,
                self._counts["unheld"],
                self._counts["relaxed"],
            )
        frames = len(qpos)
        logger.debug("%s: %d frames in %.2f s (%.2f iterations/frame)", label, frames, elapsed, iters.mean())
        return IKResult(
            qpos=qpos,
            iterations=iters,
            solve_time=elapsed,
            relaxed_steps=self._counts["relaxed"],
            unheld_steps=self._counts["unheld"],
        )


def geoms_of_bodies(model: mujoco.MjModel, bodies: Sequence[str]) -> list[int]:
    """Ids of the collision geoms (contype or conaffinity set) attached to the named bodies."""
    ids: list[int] = []
    for name in bodies:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            valid = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)]
            raise ValueError(f"bodies: no body {name!r}; valid names: {', '.join(map(str, valid))}")
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == bid and (model.geom_contype[g] or model.geom_conaffinity[g]):
                ids.append(g)
    return ids
