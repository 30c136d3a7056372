"""The latent space of a distilled model over its library release: codes per frame, and a t-SNE picture.

Every frame of every clip is encoded as the tracker would see it with the robot exactly on the reference
(its state the reference's, its previous action zero, the reference window ahead), and the encoder's mode
is normalised onto the sphere (what the decoder reads). No simulation is involved, so the picture shows
the encoder itself, not where a policy happened to go.

The t-SNE embedding is scikit-learn's (``sklearn.manifold.TSNE``, cosine distances between codes),
coloured by each clip's library tags (the paper's Move / Strike / Move+Strike figure).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from robostriker.mocap import rotations as rot
from robostriker.mocap.atomic import atomic_path
from robostriker.mocap.errors import InputError
from robostriker.retarget.library.store import open_library
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills import configio
from robostriker.skills.latent.distill import load_student, read_config
from robostriker.skills.latent.model import normalise
from robostriker.skills.tracker.env import TrackingEnvConfig
from robostriker.skills.tracker.observations import actor_terms, assemble, layout
from robostriker.skills.tracker.reference import ReferenceMotion

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ReleaseCodes:
    """Attributes:
    codes: (M, d) normalised encoder codes, one per frame.
    clip: (M,) the clip of each frame (index into ``names``).
    names: Clip names.
    tags: Each clip's tags joined by ``,`` (``"untagged"`` where it has none).
    """

    codes: np.ndarray
    clip: np.ndarray
    names: tuple[str, ...]
    tags: tuple[str, ...]


@torch.inference_mode()
def release_codes(run_dir: str | os.PathLike[str], *, checkpoint: str | None = None) -> ReleaseCodes:
    """The encoder's code at every frame of the run's release (see the module docstring)."""
    dcfg = read_config(run_dir)
    model, config, _ = load_student(run_dir, checkpoint)
    env_cfg = configio.from_dict(TrackingEnvConfig, config["env"], where="config.env")
    group = layout(
        num_joints=c.NUM_JOINTS,
        num_bodies=len(c.BODY_NAMES),
        horizon=env_cfg.horizon,
        state_estimation=env_cfg.state_estimation,
    ).actor
    reference = ReferenceMotion.from_library(
        dcfg.library, version=dcfg.version, names=dcfg.clips or None, tags=dcfg.tags or None
    )
    entries = {e.name: e for e in open_library(dcfg.library).release_info(dcfg.version).entries}
    default = np.asarray(env_cfg.action.default_joint_pos)
    codes, clips = [], []
    for k, length in enumerate(reference.lengths):
        clip = np.full(int(length), k, dtype=np.int64)
        frame = np.arange(int(length), dtype=np.int64)
        here = reference.state(clip, frame)
        terms = actor_terms(
            root_quat=here.root_quat,
            base_ang_vel_b=rot.rotate(rot.conj(here.root_quat), here.body_ang_vel_w[:, 0]),
            joint_pos=here.joint_pos,
            joint_vel=here.joint_vel,
            root_pos=here.root_pos,
            default_joint_pos=default,
            ref=reference.window(clip, frame, steps=env_cfg.horizon),
            prev_action=np.zeros((int(length), c.NUM_JOINTS)),
        )
        obs = torch.from_numpy(assemble(terms, group))
        codes.append(normalise(model.posterior(obs).mode()).numpy())
        clips.append(clip)
    tags = tuple(",".join(entries[n].tags) or "untagged" for n in reference.names)
    return ReleaseCodes(np.concatenate(codes), np.concatenate(clips), tuple(reference.names), tags)


def embed_codes(codes: np.ndarray, *, perplexity: float = 30.0, seed: int = 0) -> np.ndarray:
    """(M, 2) scikit-learn's t-SNE of (M, d) codes (cosine distances), equal codes on one point.

    A clip that holds one pose (a stand) gives hundreds of equal codes; t-SNE cannot meet its perplexity
    among exact duplicates and scatters them over the picture, so the distinct codes are embedded and
    every copy is drawn where its original lands.

    Raises:
        ValueError: Fewer than 5 distinct codes.
    """
    from sklearn.manifold import TSNE

    distinct, inverse = np.unique(np.round(codes, 6), axis=0, return_inverse=True)
    if distinct.shape[0] < 5:
        raise ValueError(f"codes: t-SNE needs at least 5 distinct codes, got {distinct.shape[0]}")
    embedded = TSNE(
        n_components=2,
        perplexity=min(perplexity, (distinct.shape[0] - 1) / 3),
        metric="cosine",
        init="pca",
        random_state=seed,
    ).fit_transform(distinct)
    return embedded[inverse.reshape(-1)]


def plot_latents(
    run_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    perplexity: float = 30.0,
    max_points: int = 3000,
    seed: int = 0,
    checkpoint: str | None = None,
) -> Path:
    """A t-SNE picture of the release's codes, coloured by tag; returns the PNG's path.

    Args:
        run_dir: The distillation run.
        out: The PNG.
        perplexity: t-SNE perplexity (lowered to fit where there are few frames).
        max_points: Frames embedded at most (evenly subsampled beyond).
        seed: Seed of the subsampling and of t-SNE.
        checkpoint: A checkpoint file (default: the run's newest).

    Raises:
        InputError: Not a distillation run, or fewer than 5 frames in the release.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    if out.suffix != ".png":
        raise InputError(f"expected a .png file name, got {out.name!r}", path=out)
    rc = release_codes(run_dir, checkpoint=checkpoint)
    m = rc.codes.shape[0]
    if m < 5:
        raise InputError(f"the release has {m} frames; t-SNE needs at least 5", path=Path(run_dir))
    rng = np.random.default_rng(seed)
    keep = np.sort(rng.choice(m, size=max_points, replace=False)) if m > max_points else np.arange(m)
    try:
        embedding = embed_codes(rc.codes[keep], perplexity=perplexity, seed=seed)
    except ValueError as exc:
        raise InputError(str(exc), path=Path(run_dir)) from None
    # A marker's area grows with the codes drawn on it, so a held pose stays visible as one point.
    _, where, copies = np.unique(embedding, axis=0, return_inverse=True, return_counts=True)
    size = 4.0 * np.sqrt(copies[where.reshape(-1)])
    tag_of_point = np.asarray(rc.tags)[rc.clip[keep]]
    fig, ax = plt.subplots(figsize=(6.4, 5.6), constrained_layout=True)
    for tag in sorted(set(rc.tags)):
        sel = tag_of_point == tag
        clips = sorted({rc.names[i] for i in np.unique(rc.clip[keep][sel])})
        ax.scatter(
            embedding[sel, 0], embedding[sel, 1], s=size[sel], alpha=0.6, label=f"{tag} ({', '.join(clips)})"
        )
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(
        f"{Path(run_dir).name}: t-SNE of {keep.size} codes ({copies.size} distinct), d = {rc.codes.shape[1]}"
    )
    legend = ax.legend(loc="best", fontsize=8)
    for handle in legend.legend_handles:
        handle.set_sizes([24.0])  # type: ignore[union-attr]
    with atomic_path(out, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    logger.info("wrote %s", out)
    return out
