"""Stage III's arena: two G1s in one scene, the contact forces between bodies, and the boxing metrics on
states and trajectories built to give known values."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robostriker.retarget.robot import g1_constants as c
from robostriker.retarget.robot import g1_model
from robostriker.strategy import metrics as m
from robostriker.strategy.arena.contacts import force_on, strike_forces
from robostriker.strategy.arena.scene import BLUE, RED, arena_model, robot_slices


def standing(
    model: mujoco.MjModel, *, distance: float, offset: float = 0.0, jab: bool = False
) -> mujoco.MjData:
    """Both robots in the default pose, ``distance`` apart on the x axis, facing each other, the blue one
    ``offset`` to the side; with ``jab`` the red robot's right arm is raised forward at chest height."""
    data = mujoco.MjData(model)
    red, blue = robot_slices(model, RED), robot_slices(model, BLUE)
    for slices, x, y, yaw in ((red, -distance / 2, 0.0, 0.0), (blue, distance / 2, offset, math.pi)):
        q = g1_model.default_qpos()
        q[:2] = x, y
        q[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        if jab and slices is red:
            q[7 + c.JOINT_NAMES.index("right_shoulder_pitch_joint")] = -0.8
            q[7 + c.JOINT_NAMES.index("right_elbow_joint")] = 1.0
        data.qpos[slices.qpos] = q
        data.ctrl[slices.ctrl] = q[7:]
    mujoco.mj_forward(model, data)
    return data


def test_the_arena_holds_two_g1s_in_the_official_order_and_steps_without_warnings() -> None:
    model = arena_model()
    assert (model.nq, model.nv, model.nu) == (72, 70, 58)
    for prefix in (RED, BLUE):
        s = robot_slices(model, prefix)
        assert [model.actuator(i).name for i in s.ctrl] == [prefix + j for j in c.JOINT_NAMES]
        assert [model.body(b).name for b in s.bodies] == [prefix + b for b in c.BODY_NAMES]
    data = standing(model, distance=2.0)
    mujoco.mj_step(model, data, 100)
    assert all(int(w.number) == 0 for w in data.warning)
    with pytest.raises(ValueError, match="prefix: expected one of red_, blue_"):
        robot_slices(model, "green_")


def test_force_on_recovers_the_weight_of_a_resting_box() -> None:
    model = mujoco.MjModel.from_xml_string(
        """<mujoco><option timestep="0.002"/><worldbody>
        <body name="table"><geom type="box" size="0.5 0.5 0.1" pos="0 0 0.1"/></body>
        <body name="box" pos="0 0 0.3"><freejoint/><geom type="box" size="0.1 0.1 0.1" mass="2"/></body>
        </worldbody></mujoco>"""
    )
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, 1500)
    box, table = model.body("box").id, model.body("table").id
    np.testing.assert_allclose(force_on(model, data, [box], [table]), [0.0, 0.0, 2 * 9.81], atol=1e-3)
    np.testing.assert_allclose(force_on(model, data, [table], [box]), [0.0, 0.0, -2 * 9.81], atol=1e-3)
    assert not force_on(model, data, [box], [box]).any()


def test_a_fist_pressed_into_the_opponents_torso_registers_on_both() -> None:
    model = arena_model()
    red, blue = robot_slices(model, RED), robot_slices(model, BLUE)
    torso, fists = strike_forces(model, standing(model, distance=2.0, jab=True), (red, blue))
    assert not torso.any() and not fists.any()
    # Red's raised right hand, 0.17 m to its right, reaches into blue's torso 0.55 m away, and only that
    # pair of geoms touches: the same force on the fist and on the torso.
    close = standing(model, distance=0.55, offset=-0.166, jab=True)
    torso, fists = strike_forces(model, close, (red, blue))
    assert torso[1] > 10.0 and torso[1] == pytest.approx(fists[0, 1])
    assert torso[0] == 0.0 and fists[0, 0] == 0.0 and not fists[1].any()
    # Newton's third law between the two robots.
    on_blue = force_on(model, close, blue.bodies.tolist(), red.bodies.tolist())
    on_red = force_on(model, close, red.bodies.tolist(), blue.bodies.tolist())
    np.testing.assert_allclose(on_blue, -on_red, atol=1e-9)
    assert np.linalg.norm(on_blue) == pytest.approx(torso[1])
    # Pushed away from red: the force on blue points along +x.
    assert on_blue[0] > 0.9 * torso[1]


def approach(speeds: list[float], *, dt: float = 0.02, start: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """A right fist moving along x towards a torso at the origin with the given speeds, one per step."""
    x = start - np.concatenate(([0.0], np.cumsum(np.asarray(speeds[:-1]) * dt)))
    pos = np.zeros((len(speeds), 2, 3))
    vel = np.zeros((len(speeds), 2, 3))
    pos[:, 0, 0] = 5.0  # the left fist stays far away
    pos[:, 1, 0] = x
    vel[:, 1, 0] = -np.asarray(speeds)
    return pos, vel


def test_an_attempt_is_a_fast_approach_and_it_lands_only_with_force() -> None:
    speeds = [2.0] * 5 + [0.0] * 5 + [2.0] * 5 + [0.0] * 5
    pos, vel = approach(speeds)
    still = np.zeros((len(speeds), 3))
    attempting = m.strike_attempts(pos, vel, still, still)
    assert not attempting[:, 0].any() and attempting[:, 1].sum() == 10
    force = np.zeros((len(speeds), 2))
    force[3, 1] = 25.0  # the first jab lands
    force[12, 1] = 5.0  # the second only grazes
    assert m.hit_efficiency(attempting, force) == (0.5, 1, 2)
    # Walking into the opponent: contact force, but no fast approach, so neither an attempt nor a hit.
    pos, vel = approach([0.5] * 20)
    attempting = m.strike_attempts(pos, vel, still[:20], still[:20])
    assert not attempting.any()
    assert m.hit_efficiency(attempting, np.full((20, 2), 30.0)) == (0.0, 0, 0)


@pytest.mark.parametrize(
    ("distance", "yaw_deg", "expected"),
    [
        (0.8, 0.0, True),
        (0.8, 20.0, True),
        (0.8, 30.0, False),
        (0.8, 180.0, False),
        (0.4, 0.0, False),
        (2.0, 0.0, False),
    ],
)
def test_engagement_needs_range_and_facing(distance: float, yaw_deg: float, expected: bool) -> None:
    yaw = math.radians(yaw_deg)
    quat = np.array([[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]])
    assert m.engaged(np.zeros((1, 3)), quat, np.array([[distance, 0.0, 0.9]]))[0] == expected


def test_engagement_rate_bos_torque_smoothness_and_win_rate_on_known_values() -> None:
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (4, 1))
    opponent = np.array([[0.8, 0, 0], [0.8, 0, 0], [3.0, 0, 0], [0.8, 0, 0]])
    assert m.engagement_rate(np.zeros((4, 3)), quat, opponent) == 0.75
    upright = np.tile(m.GRAVITY_W, (3, 1))
    assert m.base_orientation_stability(upright) == pytest.approx(1.0)
    lying = np.tile([1.0, 0.0, 0.0], (3, 1))  # gravity along the base's x axis: on its back
    assert m.base_orientation_stability(lying) == pytest.approx(math.exp(-2.0))
    tau = np.arange(5)[:, None] * np.ones((1, 29))
    assert m.torque_smoothness(tau) == pytest.approx(math.sqrt(29))
    assert m.win_rate([1, 1, -1, 0]) == 0.625
    with pytest.raises(ValueError, match="outcomes"):
        m.win_rate([2])


def _arena(**kw: object):  # type: ignore[no-untyped-def]
    from robostriker.strategy.arena.arena import Arena, ArenaConfig

    return Arena(ArenaConfig(num_arenas=2, threads=1, **kw))  # type: ignore[arg-type]


def _place(arena, red_xy, blue_xy, *, blue_lying: bool = False) -> None:  # type: ignore[no-untyped-def]
    """Both arenas: red at ``red_xy`` facing +x, blue at ``blue_xy`` facing -x."""
    qpos = np.tile(g1_model.default_qpos(), (2, 2, 1))
    qpos[:, 0, :2], qpos[:, 1, :2] = red_xy, blue_xy
    qpos[:, 1, 3:7] = [0.0, 0.0, 0.0, 1.0]
    if blue_lying:
        qpos[:, 1, 2] = 0.2
        qpos[:, 1, 3:7] = [math.cos(math.pi / 4), 0.0, -math.sin(math.pi / 4), 0.0]
    arena.sim.set_state(np.arange(2), qpos, np.zeros((2, 2, 35)))


def test_a_foot_box_on_the_floor_is_no_fall() -> None:
    """The foot's box sits 9 mm above its sole spheres: a foot sunk 12 mm into the floor (a hard landing)
    puts it down, and that must not end the bout (a lying robot does: the bout-end test)."""
    arena = _arena()
    try:
        _place(arena, (0.0, 0.0), (1.5, 0.0))
        qpos = arena.sim.state.qpos.copy()
        qpos[:, 0, 2] -= 0.012
        arena.sim.set_state(np.arange(2), qpos, np.zeros((2, 2, 35)))
        box = mujoco.mj_name2id(arena.sim.model, mujoco.mjtObj.mjOBJ_GEOM, f"{RED}left_foot_collision")
        data = arena.sim.datas[0]
        assert any(box in pair for pair in data.contact.geom[: data.ncon])
        assert not arena.sim.state.floor_contact.any()
    finally:
        arena.close()


def test_an_arena_whose_physics_blows_up_ends_its_bout_as_a_draw(caplog: pytest.LogCaptureFixture) -> None:
    """MuJoCo resets the data of a simulation that blew up; the bout must not go on from that reset."""
    arena = _arena()
    try:
        _place(arena, (0.0, 0.0), (1.5, 0.0))
        qvel = np.zeros((2, 2, 35))
        qvel[1, 0, 20] = 1e12  # a joint velocity MuJoCo refuses
        arena.sim.set_state(np.arange(2), arena.sim.state.qpos.copy(), qvel)
        with caplog.at_level("WARNING"):
            ended = arena.step(np.zeros((2, 2, 29)))
        assert arena.sim.state.diverged.tolist() == [False, True]
        assert ended.arena.tolist() == [1] and ended.outcome.tolist() == [0]
        assert "diverged" in caplog.text
        assert arena.step(np.zeros((2, 2, 29))).arena.size == 0  # restarted, and stable again
    finally:
        arena.close()


def test_the_goal_observation_is_fists_against_torsos_in_the_ego_frame() -> None:
    arena = _arena()
    try:
        _place(arena, (0.0, 0.0), (1.0, 0.0))
        s, goal = arena.sim.state, arena.goal()
        # Red faces +x from the origin: its root frame is the world's orientation.
        np.testing.assert_allclose(
            goal[0, 0, :6], (s.fist_pos_w[0, 0] - s.torso_pos_w[0, 1]).ravel(), atol=1e-6
        )
        np.testing.assert_allclose(
            goal[0, 0, 6:], (s.fist_pos_w[0, 1] - s.torso_pos_w[0, 0]).ravel(), atol=1e-6
        )
        # The scene is symmetric under a half turn about the midpoint: both robots see the same.
        np.testing.assert_allclose(goal[0, 0], goal[0, 1], atol=1e-5)
        assert goal[0, 0, 0] < -0.5  # the own fist is well short of the opponent's torso
        assert arena.proprio().shape == (2, 2, 93)
    finally:
        arena.close()


def test_a_bout_ends_on_a_fall_a_ring_out_or_the_time_limit() -> None:
    arena = _arena(bout_s=0.1)
    try:
        _place(arena, (0.0, 0.0), (1.5, 0.0), blue_lying=True)
        ended = arena.step(np.zeros((2, 2, 29)))
        assert ended.arena.tolist() == [0, 1] and ended.outcome.tolist() == [1, 1]
        assert ended.down[:, 1].all() and not ended.down[:, 0].any()
        assert (arena.steps == 0).all()  # restarted
        _place(arena, (-2.7, 0.0), (-1.5, 0.0))
        ended = arena.step(np.zeros((2, 2, 29)))
        assert ended.outcome.tolist() == [-1, -1] and ended.out[:, 0].all()
        # Standing still until the 0.1 s limit: a draw after 5 control steps.
        _place(arena, (0.0, 0.0), (1.5, 0.0))
        arena.steps[:] = 0
        for _ in range(4):
            assert arena.step(np.zeros((2, 2, 29))).arena.size == 0
        ended = arena.step(np.zeros((2, 2, 29)))
        assert ended.outcome.tolist() == [0, 0] and (ended.steps == 5).all()
    finally:
        arena.close()


def test_latent_steps_go_through_the_decoder() -> None:
    import torch

    from robostriker.skills.latent.model import LatentConfig, LatentSkillModel
    from robostriker.strategy.arena.arena import Arena, ArenaConfig

    model = LatentSkillModel(
        encoder_obs_dim=10, proprio_dim=93, num_actions=29, cfg=LatentConfig(decoder_dims=(16,))
    )
    torch.nn.init.zeros_(model.decoder[-1].weight)
    torch.nn.init.constant_(model.decoder[-1].bias, 0.1)
    arena = Arena(ArenaConfig(num_arenas=2, threads=1), skills=model.eval())
    try:
        arena.step_latent(torch.randn(2, 2, 32))
        np.testing.assert_allclose(arena.action, 0.1, atol=1e-6)
    finally:
        arena.close()
    wrong = LatentSkillModel(encoder_obs_dim=10, proprio_dim=50, num_actions=29, cfg=LatentConfig())
    with pytest.raises(ValueError, match="93 proprioception values"):
        Arena(ArenaConfig(num_arenas=1), skills=wrong)


def test_the_pettingzoo_env_passes_the_parallel_api_test() -> None:
    from pettingzoo.test import parallel_api_test

    from robostriker.skills.latent.model import LatentConfig, LatentSkillModel
    from robostriker.strategy.arena.arena import ArenaConfig
    from robostriker.strategy.arena.pettingzoo_env import BoxingParallelEnv

    model = LatentSkillModel(
        encoder_obs_dim=10, proprio_dim=93, num_actions=29, cfg=LatentConfig(decoder_dims=(16,))
    )
    env = BoxingParallelEnv(model.eval(), ArenaConfig(threads=1, bout_s=0.4))
    try:
        parallel_api_test(env, num_cycles=30)
        obs, _ = env.reset(seed=3)
        assert set(obs) == {"red", "blue"} and obs["red"].shape == (105,)
        steps = 0
        while env.agents:
            obs, rewards, terms, truncs, _ = env.step({a: np.ones(32, np.float32) for a in env.agents})
            steps += 1
        # 0.4 s at 50 Hz, unless a robot fell first; either way the bout's end is reported once.
        assert steps <= 20 and (all(truncs.values()) or all(terms.values()))
        assert rewards["red"] == -rewards["blue"]
    finally:
        env.close()
