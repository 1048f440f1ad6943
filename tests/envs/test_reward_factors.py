"""No hidden θ: on every task the reward reads no change factor that its spec does not list as θ^r,
and the pixels do not draw one.

A dynamics factor (wind, mass, a disabled joint) may reach the reward only through the motion it
causes: the tests recompute each task's stated reward from what the step produced (velocity,
energy, the state reached, the commanded action) and θ^r alone, under several values of the
dynamics factors, and require it to match the env's reward exactly.
"""

import numpy as np
import pytest

from pixel_fans.envs import make_env
from pixel_fans.envs.registry import TASKS


def _held_step(task: str, factors: dict[str, float], action: np.ndarray, **options: object):
    """One step of `task` from its seeded start with `factors` pinned: (obs, reward, info, env)."""
    env, _ = make_env(task, seed=0, **options)
    env.unwrapped.hold_factors(factors)
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(action)
    return obs, float(reward), info, env


@pytest.mark.parametrize("joint", range(6))
def test_a_disabled_cheetah_joint_still_pays_for_its_command(joint: int) -> None:
    action = np.full(6, 0.8, np.float32)
    _, reward, info, env = _held_step("half_cheetah_joint_aep", {"disabled_joint": joint}, action)
    env.close()
    assert info["applied_action"][joint] == 0.0  # the joint is off ...
    speed = -abs(info["x_velocity"] - 1.5)
    cost = 0.05 * float(np.sum(action**2))  # ... but not free
    assert reward == pytest.approx(speed - cost, abs=1e-6)


CHEETAH_FACTORS = {"wind": (0.0, 20.0), "disabled_joint": (1, 4), "target_speed": (0.5, 2.5)}
MINITAUR_FACTORS = {"mass": (0.5, 1.6), "target_speed": (0.1, 0.5)}


def _two_settings(task: str, values: dict[str, tuple[float, float]]) -> list[dict[str, float]]:
    """Two settings of all of `task`'s factors (read from its spec)."""
    env, spec = make_env(task)
    env.close()
    return [{name: values[name][k] for name in spec.theta_names} for k in (0, 1)]


@pytest.mark.parametrize("task", [name for name in TASKS if name.startswith("half_cheetah")])
def test_cheetah_rewards_read_velocity_command_and_theta_r_only(task: str) -> None:
    action = np.linspace(-0.6, 0.6, 6).astype(np.float32)
    for held in _two_settings(task, CHEETAH_FACTORS):
        _, reward, info, env = _held_step(task, held, action)
        env.close()
        target = held.get("target_speed", 1.5)
        assert reward == pytest.approx(-abs(info["x_velocity"] - target)
                                       - 0.05 * float(np.sum(action**2)), abs=1e-6)


@pytest.mark.parametrize("task", [name for name in TASKS if name.startswith("minitaur")])
def test_minitaur_rewards_read_motion_energy_and_theta_r_only(task: str) -> None:
    action = np.full(8, 0.3, np.float32)
    for held in _two_settings(task, MINITAUR_FACTORS):
        obs, reward, info, env = _held_step(task, held, action)
        env.close()
        target = held.get("target_speed", 0.3)
        assert info["target_speed"] == pytest.approx(target)
        v_x, v_y, v_z = obs[-3:]
        stated = (1.0 - abs(v_x - target) - 0.005 * info["energy"] - 0.1 * abs(v_y)
                  - 0.1 * abs(v_z))
        assert reward == pytest.approx(float(stated), abs=1e-5)


def test_minitaur_speed_aep_follows_the_r_plus_d_speed_schedule_with_the_mass_fixed() -> None:
    env, spec = make_env("minitaur_speed_aep", seed=0)
    assert spec.theta_s_names == () and spec.theta_r_names == ("target_speed",)
    speeds = []
    for _ in range(4):
        _, info = env.reset()
        speeds.append(info["theta"]["target_speed"])
        robot = env.unwrapped.robot
        assert robot.base_mass() == pytest.approx(robot.nominal_base_mass)
    env.close()
    # s_v = 0.3 + 0.2 sin(0.5 i), i = 0..3, written out
    assert speeds == pytest.approx([0.3, 0.395885, 0.468294, 0.499499], abs=1e-6)


@pytest.mark.parametrize("task", ["synthetic_fnmdp", "generated_fnmdp"])
def test_synthetic_rewards_read_the_state_action_and_theta_r_only(task: str) -> None:
    env, spec = make_env(task, seed=0)
    base = env.unwrapped
    state = np.linspace(-0.5, 0.5, spec.state_dim)
    action = np.full(spec.action_dim, 0.4)
    rewards = []
    for theta_s in (-1.0, 1.0):
        base.hold_factors({**{name: theta_s for name in spec.theta_s_names}, "theta_r": 0.2})
        env.reset(seed=3)
        base.set_state(state)
        rewards.append(env.step(action)[1])
    assert rewards[0] == rewards[1]  # the same noise draw, the same reward: θ^s is not read
    base.hold_factors({"theta_r": -0.7})
    env.reset(seed=3)
    base.set_state(state)
    assert env.step(action)[1] != rewards[0]  # θ^r is


def test_the_lift_reward_reads_no_cube_mass() -> None:
    env, _ = make_env("robosuite_lift_mass", seed=0)
    env.reset()
    env.step(np.full(7, 0.2, np.float32))
    base = env.unwrapped
    before = base._rs.reward()
    base._apply_theta({"cube_mass_scale": 1.5})  # the same scene, a heavier cube
    after = base._rs.reward()
    env.close()
    assert before == after


@pytest.mark.parametrize("show_goal", [False, True])
def test_the_reach_goal_marker_is_hidden_in_pixels_unless_asked(show_goal: bool) -> None:
    frames = []
    for goal_x in (-0.1, 0.1):
        env, _ = make_env("sawyer_reach", seed=0, pixels=True, image_size=32, frame_stack=1,
                          show_goal=show_goal)
        env.unwrapped.hold_factors({"goal_x": goal_x, "goal_y": 0.8, "goal_z": 0.2})
        obs, _ = env.reset(seed=0)
        env.close()
        frames.append(obs[-1])
    assert np.array_equal(frames[0], frames[1]) != show_goal


SAWYER_CASES = {  # task options → the goals to pin (the surround mouth's x is fixed at -0.12)
    "reach": ("sawyer_reach", {},
              [{"goal_x": x, "goal_y": 0.8, "goal_z": 0.2} for x in (-0.1, 0.05)]),
    "peg": ("sawyer_peg", {}, [{"goal_y": 0.45, "goal_z": 0.13}, {"goal_y": 0.6, "goal_z": 0.28}]),
    "peg_table": ("sawyer_peg", {"layout": "table", "reward": "indicator", "hold_peg": False},
                  [{"goal_x": x, "goal_y": 0.45, "goal_z": 0.13} for x in (-0.34, -0.2)]),
}


@pytest.mark.parametrize("case", SAWYER_CASES)
def test_sawyer_rewards_read_the_hand_or_peg_and_the_goal_only(case: str) -> None:
    task, options, goals = SAWYER_CASES[case]
    for goal in goals:
        xyz = np.array([goal.get("goal_x", -0.12), goal["goal_y"], goal["goal_z"]])
        action = np.array([0.5, -0.3, 0.2, 1.0], np.float32)
        obs, reward, _, env = _held_step(task, goal, action[:3 if case == "peg" else 4],
                                         **options)
        distance = float(np.linalg.norm(
            (obs[:3] if task == "sawyer_reach" else env.unwrapped._mw._get_site_pos("pegHead"))
            - xyz))
        env.close()
        expected = {"reach": -distance, "peg": float(distance <= 0.05) - distance,
                    "peg_table": float(distance <= 0.05)}[case]
        assert reward == pytest.approx(expected, abs=1e-6)
