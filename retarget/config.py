"""Retargeting configuration: frozen dataclasses, read from TOML by name, layered and strict.

Layers, later ones win: the robot's map (``data/retarget/g1.toml``), the skeleton family's file
(``data/retarget/families/<family>.toml``, if shipped), then the user's ``--config`` file. Every layer is
checked against the dataclass fields, so a misspelt key is an error naming the file, the key and the valid
keys, never a silently ignored setting.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from robostriker import data
from robostriker.mocap.errors import InputError


@dataclass(frozen=True)
class TaskWeight:
    """IK weights of one target.

    Attributes:
        position: mink position cost [1/m]; 0 disables the position term.
        orientation: mink orientation cost [1/rad]; 0 disables the orientation term.
        offset: Target offset in the target's segment frame (x forward, y left, z up) [m].
    """

    position: float = 0.0
    orientation: float = 0.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class StanceConfig:
    """Stance detection on the human feet and the foot lock that follows.

    Attributes:
        height: A foot lower than this above the local floor may be in stance [m].
        speed: ...and slower than this horizontally [m/s].
        min_duration: Shorter stance or swing phases are merged away [s].
        blend: Time over which a foot target eases into and out of its locked pose [s].
        weight_scale: Factor on a sole's IK weights while it is locked (unless held) and at the end of the
            blend into a lock.
        hold: Hold a locked sole exactly (equality constraints in the IK) rather than by its raised weights.
        lock_window: Width of the window over which a long stance phase's locked pose is averaged [s];
            phases up to half of it are held at one pose (see contact.py). Wider means less skating
            (a 3 s window left 5-6 mm/s on 30 Hz kicks and punches, 6 s leaves about 2) but a trim of
            the clip reaches further: up to half the window past the cut.
        floor_window: Width of the moving window that estimates the human floor height [s].
        use_source_contacts: Use the file's own foot contacts (MVNX footContacts) where present.
    """

    height: float = 0.05
    speed: float = 0.3
    min_duration: float = 0.1
    blend: float = 0.1
    weight_scale: float = 4.0
    hold: bool = True
    lock_window: float = 6.0
    floor_window: float = 2.0
    use_source_contacts: bool = True


@dataclass(frozen=True)
class SolverConfig:
    """The IK solve, frame by frame.

    Attributes:
        backend: ``"mink"`` (MuJoCo model) or ``"placo"`` (URDF export of the same model).
        qp_solver: QP solver that mink hands the problem to.
        max_iters: Cap on IK iterations per frame.
        first_frame_iters: Cap for the first frame, solved from the rest pose.
        step_tol: A frame is converged once its largest joint step is below this [rad]...
        converge_tol: ...or once an iteration's weighted target rows differ from the
            linear model's prediction by less than this (squared norm; a fist target with cost 4 is 1e-6
            away from its prediction at 0.25 mm) [cost units]...
        rel_tol: ...or once an iteration improves the targets' weighted error by less than this fraction
            (a step that makes no headway).
        damping: Levenberg-Marquardt damping of the tasks.
        velocity_limit_scale: Fraction of the official joint velocity limits to enforce (<= 1).
        collision: Avoid self-collision (arm-torso, arm-arm, leg-leg, hand-head).
        floor: Keep every collision geom above the floor plane.
        collision_margin: Distance kept between geoms that must not touch [m].
        collision_detection: Geom pairs closer than this enter the QP [m]; it must exceed the distance a
            fist covers in one frame, or a fast punch passes through before the limit sees it.
        floor_detection: Collision-geom points higher than this above the floor are left out of the QP [m];
            a point that a step takes below the floor from higher up is pushed out by the next step.
        collision_gain: Fraction of the gap beyond the margin that one IK step may close, in (0, 1].
        sweep_threshold: A frame in which some joint moves more than this also keeps geom pairs apart
            halfway from the previous frame, so that no geom passes through another between frames [rad].
        collision_max_push: Largest separation of an overlapping pair that one IK step asks for [m].
        max_step: Trust region: the largest joint change in one QP iteration [rad] (0 disables it).
        posture_cost: Cost of the weak pull towards the rest posture [1/rad].
        posture_costs: Joints with their own posture cost, as ``"PATTERN=COST"`` entries (shell-style
            joint-name patterns; a later entry wins): joints that the targets leave nearly free, which would
            otherwise swing from frame to frame (a wrist turns a hand out of a collision's way at almost no
            cost) or settle on whichever of two equivalent solutions the clip happened to reach first (a
            shoulder's three axes reach most arm poses twice).
        smooth_cost: Cost of the smoothing pass's pull of every joint towards the first pass's solution,
            Gaussian-smoothed [1/rad] (0: one pass, no smoothing; see ``pipeline.solve_smoothed``). Joints
            that the targets barely constrain (a stretched knee under a locked sole, a shoulder's yaw with
            the elbow straight) leave the per-frame objective nearly flat, so a frame-by-frame solve stops
            each frame at a different point of its iterations' swing (chatter); the pull makes such joints
            follow the smoothed trajectory, and the targets win wherever they constrain.
        smooth_sigma: Standard deviation of that smoothing, in time [s] (0: one pass).
        smooth_target_scales: Targets whose weights the smoothing pass multiplies, as
            ``"PATTERN=FACTOR"`` entries (shell-style target-name patterns; a later entry wins). The
            smoothed reference is a blurred copy of the motion (a Gaussian of 0.05 s keeps about 29% of a
            5 Hz punch's amplitude), so pulling the arms towards it pulls the fists off their targets; a
            stronger fist weight in that pass keeps them there while the pull still settles the joints
            that the targets leave free. (Stronger sole weights would make the kicking leg chatter.)
        joint_ranges: Narrower ranges for the IK than the official ones, as ``"PATTERN=LOW,HIGH"`` entries
            [rad] (shell-style joint-name patterns; intersected with the official range). The G1's knee
            bends 5 degrees backwards: a stretched leg then has two IK solutions mirrored about the
            straight knee, and frames that flip between them snap the knee by tenths of a radian.
        lm_damping: Levenberg-Marquardt damping of each target (grows with its error; slows convergence).
        hold_scale: Factor on the IK weights of a held target (a locked sole): its height and orientation
            stay weighted while its horizontal position is held exactly.
        extrapolate: Warm-start each frame at the constant-velocity prediction from the two before it.
    """

    backend: Literal["mink", "placo"] = "mink"
    qp_solver: str = "daqp"
    max_iters: int = 8
    first_frame_iters: int = 200
    step_tol: float = 2e-3
    converge_tol: float = 1e-4
    rel_tol: float = 1e-3
    damping: float = 1e-3
    velocity_limit_scale: float = 1.0
    collision: bool = True
    floor: bool = True
    collision_margin: float = 0.005
    collision_detection: float = 0.05
    floor_detection: float = 0.02
    collision_gain: float = 0.5
    collision_max_push: float = 0.01
    sweep_threshold: float = 0.1
    max_step: float = 0.1
    posture_cost: float = 0.02
    posture_costs: tuple[str, ...] = ()
    smooth_cost: float = 2.0
    smooth_sigma: float = 0.05
    smooth_target_scales: tuple[str, ...] = ("*_fist=2.0",)
    joint_ranges: tuple[str, ...] = ()
    lm_damping: float = 0.0
    hold_scale: float = 4.0
    extrapolate: bool = True


@dataclass(frozen=True)
class PostConfig:
    """Frame rates, and the post-processing of the solved trajectory.

    Attributes:
        fps: Output frame rate [Hz]; the human clip is resampled to it before the solve.
        resample: How the human clip is resampled to ``fps``: ``"cubic"`` splines (continuous velocities
            and accelerations) or ``"linear"`` with slerp, whose kink at every source frame the IK
            follows (see :func:`robostriker.mocap.ops.resample`).
        smoothing_sigma: Standard deviation of the Gaussian smoothing of joint trajectories [s]; off by
            default, since the IK's velocity band already makes trajectories smooth. A non-negative kernel
            keeps joint ranges and velocity limits (see post.py), but averaging two collision-free frames
            can bring a hand into the torso, so contacts are not guaranteed with smoothing on.
    """

    fps: float = 50.0
    resample: Literal["cubic", "linear"] = "cubic"
    smoothing_sigma: float = 0.0


@dataclass(frozen=True)
class CollisionConfig:
    """Which body groups must keep apart (self-collision avoidance in the IK).

    With no pairs given, the IK avoids every self-collision pair of the robot model (the same pairs that
    validation checks), with the sole contact points standing in for the feet only against the floor.

    Attributes:
        groups: Group name -> robot body names whose collision geoms form the group.
        pairs: Pairs of group names that must not interpenetrate.
    """

    groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    pairs: tuple[tuple[str, str], ...] = ()

    def body_pairs(self) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
        """The pairs as body-name lists; an unknown group name is a ValueError listing the groups."""
        out = []
        for a, b in self.pairs:
            for g in (a, b):
                if g not in self.groups:
                    raise ValueError(f"collision.pairs: no group {g!r}; groups: {', '.join(self.groups)}")
            out.append((self.groups[a], self.groups[b]))
        return out


@dataclass(frozen=True)
class BalanceConfig:
    """The balance pass (see balance.py): the CoM moved so that its zero-moment point stays on the soles.

    Attributes:
        enabled: Run the pass on the output trajectory (off by default: it changes the motion).
        margin: Distance the zero-moment point keeps inside the stance soles' hull [m].
        slide_clearance: A swing phase whose foot never lifts its lowest sole point higher than this may
            become a sliding support [m]...
        slide_unsupported: ...if the other foot cannot carry the body in at least this share of it [-].
        velocity_weight: Weight of the CoM offset's squared velocity against its squared size [s^2].
        accel_weight: Weight of its squared acceleration [s^4]; keeps the offset from buying balance with
            jerky CoM accelerations.
        slack_weight: Cost of a frame's constraint giving way, against the squared offset [-]; large, so
            that slack appears only where no offset can satisfy every frame.
        com_cost: IK cost of the CoM target, horizontally [1/m]...
        com_height_cost: ...and vertically [1/m].
        sole_cost: IK cost of each sole's first-pass pose [1/m, 1/rad].
        pelvis_cost: IK cost of the pelvis's first-pass orientation [1/rad].
        leg_posture_cost: IK cost of the legs' first-pass joint angles [1/rad] (low: the legs move the CoM)...
        upper_posture_cost: ...and of the waist's and arms' [1/rad] (high: the upper body keeps its pose).
        damping: Levenberg-Marquardt damping of the IK steps.
        iterations: Cap on IK iterations per frame.
        qp_solver: QP solver (a qpsolvers name) for the offset and the IK steps.
    """

    enabled: bool = False
    margin: float = 0.01
    slide_clearance: float = 0.1
    slide_unsupported: float = 0.5
    velocity_weight: float = 0.01
    accel_weight: float = 4e-4
    slack_weight: float = 1e4
    com_cost: float = 2.0
    com_height_cost: float = 1.0
    sole_cost: float = 100.0
    pelvis_cost: float = 1.0
    leg_posture_cost: float = 0.05
    upper_posture_cost: float = 1.0
    damping: float = 1e-2
    iterations: int = 30
    qp_solver: str = "daqp"


@dataclass(frozen=True)
class RetargetConfig:
    """Everything that decides a retargeting result; saved beside every output."""

    robot: str = "g1"
    points: dict[str, str] = field(default_factory=dict)
    tasks: dict[str, TaskWeight] = field(default_factory=dict)
    stance: StanceConfig = field(default_factory=StanceConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    post: PostConfig = field(default_factory=PostConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    balance: BalanceConfig = field(default_factory=BalanceConfig)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """sha256 of the resolved config (canonical JSON)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def replace(self, **changes: Any) -> RetargetConfig:
        return dataclasses.replace(self, **changes)


def _check_keys(layer: dict[str, Any], cls: type, *, path: str, prefix: str = "") -> None:
    """Raise an InputError for any key of ``layer`` that ``cls`` has no field for."""
    hints = typing.get_type_hints(cls)
    for key, value in layer.items():
        where = f"{prefix}{key}"
        if key not in hints:
            raise InputError(
                f"unknown key {where!r}; valid keys here: {', '.join(sorted(hints))}", path=path, where=where
            )
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                raise InputError(f"{where!r} must be a table", path=path, where=where)
            _check_keys(value, hint, path=path, prefix=f"{where}.")  # type: ignore[arg-type]
        elif typing.get_origin(hint) is dict:
            if not isinstance(value, dict):
                raise InputError(f"{where!r} must be a table", path=path, where=where)
            item = typing.get_args(hint)[1]
            for name, sub in value.items():
                if dataclasses.is_dataclass(item):
                    if not isinstance(sub, dict):
                        raise InputError(
                            f"'{where}.{name}' must be a table", path=path, where=f"{where}.{name}"
                        )
                    _check_keys(sub, item, path=path, prefix=f"{where}.{name}.")  # type: ignore[arg-type]
                elif typing.get_origin(item) is tuple:
                    if not isinstance(sub, list) or not all(isinstance(x, str) for x in sub):
                        raise InputError(
                            f"'{where}.{name}' must be a list of names", path=path, where=f"{where}.{name}"
                        )
                elif not isinstance(sub, str):
                    raise InputError(f"'{where}.{name}' must be a string", path=path, where=f"{where}.{name}")


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        out[key] = (
            _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
        )
    return out


def _build(cls: type, values: dict[str, Any], *, path: str, prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        hint = hints[key]
        where = f"{prefix}{key}"
        if dataclasses.is_dataclass(hint):
            kwargs[key] = _build(hint, value, path=path, prefix=f"{where}.")  # type: ignore[arg-type]
        elif typing.get_origin(hint) is dict:
            item = typing.get_args(hint)[1]
            if dataclasses.is_dataclass(item):
                item_cls = typing.cast(type, item)
                kwargs[key] = {
                    n: _build(item_cls, v, path=path, prefix=f"{where}.{n}.") for n, v in value.items()
                }
            elif typing.get_origin(item) is tuple:
                kwargs[key] = {n: tuple(str(x) for x in v) for n, v in value.items()}
            else:
                kwargs[key] = dict(value)
        else:
            kwargs[key] = _coerce(hint, value, path=path, where=where)
    return cls(**kwargs)


def _coerce(hint: Any, value: Any, *, path: str, where: str) -> Any:
    origin = typing.get_origin(hint)
    if origin is Literal:
        allowed = typing.get_args(hint)
        if value not in allowed:
            raise InputError(
                f"expected one of {', '.join(map(repr, allowed))}, got {value!r}", path=path, where=where
            )
        return value
    if origin is tuple and typing.get_args(hint)[-1] is Ellipsis:
        # A variable-length tuple: of names, or of fixed-size tuples of names (e.g. collision pairs).
        inner = typing.get_args(hint)[0]
        if not isinstance(value, list | tuple):
            raise InputError(f"expected a list, got {value!r}", path=path, where=where)
        return tuple(_coerce(inner, v, path=path, where=f"{where}[{i}]") for i, v in enumerate(value))
    if origin is tuple and all(a is str for a in typing.get_args(hint)):
        n = len(typing.get_args(hint))
        if (
            not isinstance(value, list | tuple)
            or len(value) != n
            or not all(isinstance(v, str) for v in value)
        ):
            raise InputError(f"expected a list of {n} names, got {value!r}", path=path, where=where)
        return tuple(value)
    if origin is tuple:
        n = len(typing.get_args(hint))
        if not isinstance(value, list | tuple) or len(value) != n:
            raise InputError(f"expected a list of {n} numbers, got {value!r}", path=path, where=where)
        return tuple(float(v) for v in value)
    if hint is bool:
        if not isinstance(value, bool):
            raise InputError(f"expected true or false, got {value!r}", path=path, where=where)
        return value
    if hint in (int, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"expected a number, got {value!r}", path=path, where=where)
        return hint(value)
    if hint is str or (isinstance(hint, types.UnionType) and str in typing.get_args(hint)):
        return str(value)
    return value


def read_toml(path: Path) -> dict[str, Any]:
    """A TOML file as a dict; a syntax error is an InputError naming the file."""
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", path=path) from None


def load_config(
    *, family: str | None = None, user_file: str | Path | None = None, robot: str = "g1"
) -> RetargetConfig:
    """The resolved retargeting config for ``robot`` and a skeleton ``family``, with the user's overrides.

    Raises:
        InputError: A layer is not TOML, or names a key that the config does not have.
    """
    layers: list[Path] = [data.path("retarget", f"{robot}.toml")]
    if family is not None:
        fam = data.path("retarget", "families", f"{family}.toml")
        if fam.is_file():
            layers.append(fam)
    if user_file is not None:
        user = Path(user_file)
        if not user.is_file():
            raise InputError("config file not found", path=user)
        layers.append(user)
    merged: dict[str, Any] = {}
    for layer_path in layers:
        layer = read_toml(layer_path)
        _check_keys(layer, RetargetConfig, path=str(layer_path))
        merged = _merge(merged, layer)
    return _build(RetargetConfig, merged, path=str(layers[-1]))
