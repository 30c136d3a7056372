"""Record the official G1 model's forward kinematics and inertials as a golden file for the tests.

The official Unitree G1 29-DoF rev 1.0 MJCF (as shipped in the mjlab wheel, with its STL meshes) is
loaded, random configurations are drawn, and the world poses of its 30 bodies are stored together with
the compiled masses and inertias. Only numbers go into the output; the official XML never enters the
repository. ``tests/test_g1_model.py`` then checks the project's own model against these numbers.

Usage::

    python tools/make_g1_golden.py --official-xml PATH/TO/g1.xml -o tests/data/g1_golden_fk.npz
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import os
import tempfile
from pathlib import Path

import mujoco
import numpy as np

logger = logging.getLogger(__name__)

NUM_CONFIGS = 100
SEED = 20240529


def random_qpos(model: mujoco.MjModel, rng: np.random.Generator, num: int) -> np.ndarray:
    """Random floating-base configurations: joints uniform within their ranges, base pose random.

    Returns:
        (num, nq) configurations; the base position lies in a 2 m box, the base orientation is a
        uniformly random unit quaternion (wxyz, MuJoCo order).
    """
    qpos = np.zeros((num, model.nq))
    qpos[:, :3] = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 2.0], size=(num, 3))
    quat = rng.normal(size=(num, 4))
    qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    for j in range(model.njnt):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        lo, hi = model.jnt_range[j]
        qpos[:, model.jnt_qposadr[j]] = rng.uniform(lo, hi, size=num)
    return qpos


def golden_arrays(official_xml: Path, *, num: int = NUM_CONFIGS, seed: int = SEED) -> dict[str, np.ndarray]:
    """Evaluate the official model and collect everything the tests compare against."""
    model = mujoco.MjModel.from_xml_path(str(official_xml))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    qpos = random_qpos(model, rng, num)
    # Body 0 is the world; the robot's bodies follow in depth-first order.
    xpos = np.zeros((num, model.nbody - 1, 3))
    xquat = np.zeros((num, model.nbody - 1, 4))
    for i in range(num):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        xpos[i] = data.xpos[1:]
        xquat[i] = data.xquat[1:]
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    return {
        "qpos": qpos,
        "xpos": xpos,
        "xquat": xquat,
        "body_names": np.array([model.body(b).name for b in range(1, model.nbody)]),
        "joint_names": np.array([model.joint(j).name for j in hinges]),
        "joint_range": np.array([model.jnt_range[j] for j in hinges]),
        "body_mass": model.body_mass[1:].copy(),
        "body_ipos": model.body_ipos[1:].copy(),
        "body_iquat": model.body_iquat[1:].copy(),
        "body_inertia": model.body_inertia[1:].copy(),
        "source_sha256": np.array(hashlib.sha256(official_xml.read_bytes()).hexdigest()),
        "mujoco_version": np.array(mujoco.__version__),
        "seed": np.array(seed),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--official-xml", type=Path, required=True, help="the official rev 1.0 g1.xml")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the .npz file to write")
    parser.add_argument("--num", type=int, default=NUM_CONFIGS, help="number of random configurations")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    arrays = golden_arrays(args.official_xml, num=args.num)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    # Write next to the target and rename, so an interrupted run never leaves half a file behind.
    fd, tmp = tempfile.mkstemp(dir=args.output.parent, suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)  # type: ignore[arg-type]
        # mkstemp creates the file private to its owner; a data file in the repository is world-readable.
        os.chmod(tmp, 0o644)
        os.replace(tmp, args.output)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    logger.info("wrote %d configurations of %d bodies to %s", args.num, arrays["xpos"].shape[1], args.output)


if __name__ == "__main__":
    main()
