"""The batched tracking environment: physics state, resets, observations, sampling and randomisation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robostriker.mocap import rotations as rot
from robostriker.retarget.robot import g1_constants as c
from robostriker.retarget.robot import g1_model
from robostriker.retarget.robot.kinematics import clip_from_qpos
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig, robot_state
from robostriker.skills.tracker.randomization import DomainRandomizationConfig
from robostriker.skills.tracker.reference import ReferenceMotion
from robostriker.skills.tracker.sampling import AdaptiveSampler, AdaptiveSamplingConfig
from robostriker.skills.tracker.sim import BatchedSim
from robostriker.skills.tracker.tracking import TrackingRewardConfig, tracking_errors, tracking_reward

NO_DR = DomainRandomizationConfig(enabled=False)


def punch_clip(seconds: float = 1.0, fps: float = 50.0, *, amplitude: float = 1.0):  # type: ignore[no-untyped-def]
    """A standing G1 that raises and lowers its left arm (forward kinematics of the project's model)."""
    T = round(seconds * fps) + 1
    qpos = np.tile(g1_model.default_qpos(), (T, 1))
    phase = np.sin(np.linspace(0.0, np.pi, T))
    shoulder = 7 + c.JOINT_NAMES.index("left_shoulder_pitch_joint")
    elbow = 7 + c.JOINT_NAMES.index("left_elbow_joint")
    qpos[:, shoulder] -= 0.8 * amplitude * phase
    qpos[:, elbow] -= 0.5 * amplitude * phase
    return clip_from_qpos(
        g1_model.load_model(scene=False), qpos, fps=fps, contacts=np.ones((T, 2), dtype=bool)
    )


@pytest.fixture(scope="module")
def reference() -> ReferenceMotion:
    return ReferenceMotion([punch_clip(1.0), punch_clip(0.5)], names=["raise", "short"])


def test_reset_places_every_robot_exactly_on_its_reference(reference: ReferenceMotion) -> None:
    env = TrackingEnv(reference, TrackingEnvConfig(num_envs=6, threads=2, randomization=NO_DR))
    try:
        state = robot_state(env.sim)
        ref = reference.state(env.clip, env.frame)
        errors = tracking_errors(state, ref)
        for name in ("root_pos", "root_ori", "body_pos", "body_ori"):
            np.testing.assert_allclose(errors[name], 0.0, atol=1e-12, err_msg=name)
        total, _ = tracking_reward(state, ref)
        # Velocities come from the simulator (joint rates) against finite differences of the clip: equal
        # to a small fraction of the sigmas, so the reward is all but the maximum.
        np.testing.assert_allclose(total, TrackingRewardConfig().max_tracking_reward, rtol=1e-3)
    finally:
        env.close()


def test_body_velocities_match_finite_differences_of_the_poses() -> None:
    sim = BatchedSim(2, threads=1)
    try:
        q = np.tile(g1_model.default_qpos(), (2, 1))
        q[:, 2] += 0.5  # In the air: no contact, the motion is smooth.
        v = np.random.default_rng(0).normal(scale=0.5, size=(2, sim.base_model.nv))
        sim.set_state(np.arange(2), q, v)
        p0 = sim.state.xpos.copy()
        dt = sim.base_model.opt.timestep
        sim.step(sim.state.qpos[:, 7:].copy(), nstep=1)
        sim.finish_gather()
        fd = (sim.state.xpos - p0) / dt
        # The integrator moves positions with the new velocities, so the difference quotient over one step
        # is the velocity after it, up to the curvature of the rotations within the step (O(dt)).
        np.testing.assert_allclose(fd, sim.state.lin_vel_w, atol=1e-2)
        assert np.abs(sim.state.lin_vel_w).max() > 0.1
    finally:
        sim.close()


def test_step_is_deterministic_and_independent_of_thread_count(reference: ReferenceMotion) -> None:
    runs = []
    for threads in (1, 2):
        env = TrackingEnv(reference, TrackingEnvConfig(num_envs=5, threads=threads, seed=3))
        actions = torch.from_numpy(np.random.default_rng(1).normal(scale=0.3, size=(10, 5, 29))).float()
        rewards = [env.step(a)[1] for a in actions]
        runs.append((torch.stack(rewards), env.get_observations()["critic"].clone()))
        env.close()
    torch.testing.assert_close(runs[0][0], runs[1][0], rtol=0, atol=0)
    torch.testing.assert_close(runs[0][1], runs[1][1], rtol=0, atol=0)


def test_observation_sizes_match_the_layout_and_are_finite(reference: ReferenceMotion) -> None:
    env = TrackingEnv(reference, TrackingEnvConfig(num_envs=4, threads=1))
    try:
        obs = env.get_observations()
        assert obs["actor"].shape == (4, env.layout.actor_dim) == (4, 269)
        assert obs["critic"].shape == (4, env.layout.critic_dim)
        for _ in range(5):
            obs, rew, done, extras = env.step(torch.zeros(4, 29))
        assert torch.isfinite(obs["critic"]).all() and torch.isfinite(rew).all()
        assert extras["time_outs"].dtype == torch.bool and done.shape == (4,)
    finally:
        env.close()


def test_reference_offset_in_the_actor_observation_is_in_the_base_frame(reference: ReferenceMotion) -> None:
    env = TrackingEnv(reference, TrackingEnvConfig(num_envs=1, threads=1, randomization=NO_DR))
    try:
        names = [n for n, _ in env.layout.actor]
        start = dict(zip(names, np.cumsum([0] + [k for _, k in env.layout.actor]), strict=False))
        i = start["ref_root_pos_b"]
        # On the reference, the offset of the current step is zero and the relative rotation is identity.
        a = env.get_observations()["actor"][0].numpy()
        np.testing.assert_allclose(a[i : i + 3], 0.0, atol=1e-6)
        j = start["ref_root_rot6d_b"]
        np.testing.assert_allclose(a[j : j + 6], [1, 0, 0, 1, 0, 0], atol=1e-6)
        g = start["gravity_b"]
        expected = rot.rotate(rot.conj(env.sim.state.qpos[0, 3:7]), np.array([0.0, 0.0, -1.0]))
        np.testing.assert_allclose(a[g : g + 3], expected, atol=1e-6)
    finally:
        env.close()


def test_falling_robot_terminates_and_the_clip_end_is_a_time_out(reference: ReferenceMotion) -> None:
    env = TrackingEnv(reference, TrackingEnvConfig(num_envs=8, threads=2, randomization=NO_DR))
    try:
        failed = timed_out = 0
        for _ in range(60):
            # Actions that fling every joint to a limit: the robot falls.
            _, _, done, extras = env.step(torch.full((8, 29), 4.0))
            failed += int((done.bool() & ~extras["time_outs"]).sum())
            timed_out += int(extras["time_outs"].sum())
        assert failed > 0
        # Starting exactly at the last usable frame, the next step reaches the clip's end: a time-out.
        last = reference.lengths[0] - 2
        env.reset_envs(np.arange(8), clip=np.zeros(8, np.int64), frame=np.full(8, last))
        _, _, done, extras = env.step(torch.zeros(8, 29))
        assert bool(extras["time_outs"].all()) and bool(done.all())
        assert env.ended.success.all()
    finally:
        env.close()


def test_an_environment_whose_physics_blows_up_ends_its_episode_as_a_failure(
    reference: ReferenceMotion, caplog: pytest.LogCaptureFixture
) -> None:
    env = TrackingEnv(reference, TrackingEnvConfig(num_envs=2, threads=1, randomization=NO_DR))
    try:
        qvel = env.sim.state.qvel.copy()
        qvel[1, 20] = 1e12  # a joint velocity MuJoCo refuses: it resets that environment's data
        env.sim.set_state(np.arange(2), env.sim.state.qpos.copy(), qvel)
        with caplog.at_level("WARNING"):
            _, _, done, extras = env.step(torch.zeros(2, 29))
        assert env.sim.state.diverged.tolist() == [False, True]
        assert done.tolist() == [0, 1] and not bool(extras["time_outs"][1])
        assert env.ended.env_ids.tolist() == [1] and not env.ended.success.any()
        assert "diverged" in caplog.text
    finally:
        env.close()


def test_adaptive_sampler_moves_starts_towards_failures() -> None:
    sampler = AdaptiveSampler(np.array([251, 101]), fps=50.0, cfg=AdaptiveSamplingConfig(ema=0.5))
    assert sampler.num_bins == 5 + 2
    p0 = sampler.probabilities()
    np.testing.assert_allclose(p0.sum(), 1.0)
    for _ in range(10):
        sampler.record_failures(np.array([0, 0, 0]), np.array([160, 170, 180]))  # bin 3 of clip 0
        sampler.update()
    p = sampler.probabilities()
    np.testing.assert_allclose(p.sum(), 1.0)
    assert p.argmax() == 3 and p[2] > p0[2] and p[0] < p0[0]
    # The bin before a failure is raised too (its states lead into the failure); other clips are not.
    assert p[2] > p[4]
    clip, frame = sampler.sample(np.random.default_rng(0), 4000)
    in_bin3 = (clip == 0) & (frame >= 150) & (frame < 200)
    assert in_bin3.mean() > 0.5
    assert np.all(frame < np.array([250, 100])[clip])


def test_randomisation_changes_each_model_within_its_ranges() -> None:
    from robostriker.skills.tracker.randomization import randomize_models

    sim = BatchedSim(4, threads=1)
    try:
        cfg = DomainRandomizationConfig()
        drawn = randomize_models(sim.models, sim.base_model, np.random.default_rng(0), cfg)
        masses = np.array([m.body_mass[1:] / sim.base_model.body_mass[1:] for m in sim.models])
        np.testing.assert_allclose(masses, drawn["mass_scale"])
        assert masses.min() >= 0.9 and masses.max() <= 1.1 and len({tuple(r) for r in masses}) == 4
        kp = np.array([m.actuator_gainprm[:, 0] / sim.base_model.actuator_gainprm[:, 0] for m in sim.models])
        np.testing.assert_allclose(kp, drawn["kp"])
        assert all(0.3 <= m.geom_friction[1:, 0].max() <= 1.6 for m in sim.models)
    finally:
        sim.close()


def test_a_single_clip_view_matches_its_rows_of_the_whole(reference: ReferenceMotion) -> None:
    one = reference.single(1)
    assert one.names == ("short",) and one.lengths.tolist() == [reference.lengths[1]]
    frames = np.arange(one.lengths[0])
    a = one.state(np.zeros_like(frames), frames)
    b = reference.state(np.ones_like(frames), frames)
    np.testing.assert_array_equal(a.body_pos_w, b.body_pos_w)
    np.testing.assert_array_equal(
        one.relative(np.zeros(2, np.int64), np.array([0, 3]))[0],
        reference.relative(np.ones(2, np.int64), np.array([0, 3]))[0],
    )
    with pytest.raises(ValueError, match="index"):
        reference.single(2)


def test_a_randomised_models_subtree_com_is_that_of_a_model_compiled_with_its_masses() -> None:
    """After the link masses are scaled the derived constants must follow (``mj_setConst``): the subtree
    masses, hence ``subtree_com``, of the randomised model equal those of a freshly compiled model with
    the same masses and inertias."""
    import mujoco

    from robostriker.skills.tracker.randomization import randomize_models
    from robostriker.skills.tracker.sim import tracking_model

    base = tracking_model()
    model = tracking_model()
    randomize_models([model], base, np.random.default_rng(3), DomainRandomizationConfig())
    spec = g1_model.build_scene_spec()
    for b in range(1, model.nbody):
        body = spec.body(model.body(b).name)
        body.mass = float(model.body_mass[b])
        body.inertia = model.body_inertia[b].copy()
    fresh = spec.compile()
    assert not np.allclose(model.body_mass, base.body_mass)
    np.testing.assert_allclose(model.body_mass, fresh.body_mass, rtol=1e-12)
    np.testing.assert_allclose(model.body_subtreemass, fresh.body_subtreemass, rtol=1e-12)
    qpos = g1_model.default_qpos()
    qpos[7:] += 0.3 * np.sin(np.arange(29))  # a pose whose CoM depends on every link's mass
    coms = []
    for m in (model, fresh, base):
        d = mujoco.MjData(m)
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        coms.append(d.subtree_com.copy())
    np.testing.assert_allclose(coms[0], coms[1], atol=1e-12)
    assert np.abs(coms[0][1] - coms[2][1]).max() > 1e-4  # the masses do move the whole-body CoM


def test_limb_floor_contacts_are_frictionless_and_the_soles_keep_friction() -> None:
    """``limb_condim = 1`` must reach the floor contacts: MuJoCo uses the larger condim of two geoms of
    equal priority, and the floor's is 3, so the robot's geoms outrank the floor."""
    import mujoco

    from robostriker.mocap import rotations as rot
    from robostriker.skills.tracker.sim import tracking_model

    model = tracking_model()
    data = mujoco.MjData(model)
    qpos = g1_model.default_qpos()
    qpos[2] = 0.15
    qpos[3:7] = rot.from_euler("x", np.array([np.pi / 2]))  # lying on its right side
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    dims: dict[str, list[int]] = {"sole": [], "limb": []}
    for i in range(data.ncon):
        g1, g2 = data.contact.geom[i]
        if floor not in (g1, g2):
            continue
        other = model.geom(g2 if g1 == floor else g1).name
        dims["sole" if "sole" in other else "limb"].append(int(data.contact.dim[i]))
    assert len(dims["limb"]) >= 10 and dims["sole"], dims
    assert set(dims["limb"]) == {1}
    assert set(dims["sole"]) == {3}


def test_a_foot_box_on_the_floor_counts_as_ground_contact_but_not_as_a_fall() -> None:
    """The tracker's penalty counts every floor contact off the soles; a fall needs a body off the feet.
    The foot's box sits 9 mm above its sole spheres, so a robot sunk 12 mm (a hard landing) puts both
    boxes on the floor; a robot lying on its side puts its limbs there."""
    sim = BatchedSim(2, threads=1)
    try:
        qpos = np.tile(g1_model.default_qpos(), (2, 1))
        qpos[0, 2] -= 0.012
        qpos[1, 2] = 0.15
        qpos[1, 3:7] = rot.from_euler("x", np.array([np.pi / 2]))[0]
        sim.set_state(np.arange(2), qpos, np.zeros((2, 35)))
        s = sim.state
        assert s.foot_contact[0].all() and s.ground_contacts[0] > 0 and s.fall_contacts[0] == 0
        assert s.fall_contacts[1] > 0 and s.ground_contacts[1] >= s.fall_contacts[1]
    finally:
        sim.close()
