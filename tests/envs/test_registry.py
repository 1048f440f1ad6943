"""The task table, `python -m pixel_fans.envs`, and errors for unknown or unusable tasks."""

import subprocess
import sys

import numpy as np
import pytest

from pixel_fans.envs import TASKS, UnknownTask, make_env
from pixel_fans.envs.registry import parse_task_options

PAPER_TASKS = [
    "sawyer_peg", "sawyer_reach", "half_cheetah_wind_cont", "half_cheetah_wind_aep",
    "half_cheetah_wind_aep_damping", "half_cheetah_wind_aep_linear", "half_cheetah_wind_wep",
    "half_cheetah_joint_aep", "half_cheetah_speed_aep", "half_cheetah_wind_speed_aep",
    "minitaur_mass_cont", "minitaur_mass_wep", "minitaur_mass_speed_aep",
]


def test_listing_names_every_task() -> None:
    out = subprocess.run([sys.executable, "-m", "pixel_fans.envs"], capture_output=True,
                         text=True, check=True).stdout
    for name in [*PAPER_TASKS, "synthetic_fnmdp"]:
        assert name in out
    assert any(name.startswith("robosuite_") for name in TASKS)
    assert "robosuite_" in out
    assert "degree=0.5, wind_scale=1.0, episode_length=50" in out  # the --task-options column


def test_unknown_task_names_the_closest() -> None:
    with pytest.raises(UnknownTask, match="did you mean sawyer_peg"):
        make_env("sawyer_pge")


def test_gym_task_box_actions_only() -> None:
    env, spec = make_env("gym:Pendulum-v1", seed=3)
    obs, info = env.reset()
    assert obs.dtype == np.float32 and obs.shape == spec.obs_shape == (3,)
    assert info["theta"] == {} and spec.episode_length == 200 and spec.action_dim == 1
    again, _ = make_env("gym:Pendulum-v1", seed=3)
    assert np.array_equal(again.reset()[0], obs)
    with pytest.raises(ValueError, match="not a Box"):
        make_env("gym:CartPole-v1")
    with pytest.raises(ValueError, match="doesn't exist"):
        make_env("gym:NoSuchEnv-v0")


def test_task_options_parse_and_name_what_a_task_takes() -> None:
    assert parse_task_options("half_cheetah_wind_speed_aep", "degree=0.3, wind_scale=2") == {
        "degree": 0.3, "wind_scale": 2}
    assert parse_task_options("sawyer_peg", None) == {}
    assert parse_task_options("gym:Pendulum-v1", "g=5.0,render_mode=rgb_array") == {
        "g": 5.0, "render_mode": "rgb_array"}  # any gym.make argument
    with pytest.raises(ValueError, match=r"sawyer_peg has no option degree "
                       r"\(its options: episode_length, layout, reward, hold_peg\)"):
        parse_task_options("sawyer_peg", "degree=1")
    with pytest.raises(ValueError, match="image_size is set by the run's own flags"):
        parse_task_options("gym:Pendulum-v1", "image_size=16")
    with pytest.raises(ValueError, match="'degree' is not KEY=VALUE"):
        parse_task_options("half_cheetah_wind_speed_aep", "degree")
    env, _ = make_env("gym:Pendulum-v1", **parse_task_options("gym:Pendulum-v1", "g=2.5"))
    assert env.unwrapped.g == 2.5


def test_every_constructor_option_is_a_task_option_read_from_the_class_itself() -> None:
    import importlib
    import inspect

    from pixel_fans.envs.registry import RUN_FLAGS, TASKS

    for entry in TASKS.values():
        module_name, class_name = entry.builder.split(":")
        cls = getattr(importlib.import_module(f"pixel_fans.envs.{module_name}"), class_name)
        signature = inspect.signature(cls.__init__).parameters
        expected = {name: p.default for name, p in signature.items()
                    if p.default is not p.empty and name not in RUN_FLAGS
                    and name not in entry.kwargs}
        assert entry.options == expected, entry.name
        text = ",".join(f"{key}={value}" for key, value in expected.items()
                        if isinstance(value, (int, float)) and not isinstance(value, bool))
        assert set(parse_task_options(entry.name, text)) <= set(expected)
    assert TASKS["robosuite_lift_mass"].options["episode_length"] == 100
    assert parse_task_options("minitaur_mass_cont", "target_speed=0.4") == {"target_speed": 0.4}
    assert parse_task_options("synthetic_fnmdp", "state_dim=4") == {"state_dim": 4}


@pytest.mark.parametrize("task, length", [("half_cheetah_wind_aep", 50), ("synthetic_fnmdp", 50),
                                          ("minitaur_speed_aep", 100)])
def test_the_episode_length_is_the_constructors_and_an_option(task: str, length: int) -> None:
    from pixel_fans.envs.registry import get_task

    env, spec = make_env(task)
    assert get_task(task).episode_length == spec.episode_length == length
    env.close()
    env, spec = make_env(task, **parse_task_options(task, "episode_length=7"))
    assert spec.episode_length == 7
    env.close()


def test_options_that_do_not_apply_to_a_variant_are_refused() -> None:
    with pytest.raises(ValueError, match="degree applies to half_cheetah_wind_speed_aep only"):
        make_env("half_cheetah_wind_aep", degree=0.3)
    with pytest.raises(ValueError, match="joint_aep has no wind"):
        make_env("half_cheetah_joint_aep", wind_scale=2.0)
    with pytest.raises(ValueError, match="target_speed is the change factor of speed_aep"):
        make_env("minitaur_speed_aep", target_speed=0.4)
