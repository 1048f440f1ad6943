"""Half-Cheetah under the non-stationary changes of appendix C.1.

The robot is gymnasium's HalfCheetah-v5 model (its own XML, frame skip 5, dt = 0.05 s), stepped
here directly so that the env owns its camera and the bare-MuJoCo benchmark measures the same
scene. Episodes last 50 steps.

Reward, in every variant (Table A1's returns are all negative, which fits velocity tracking, the
form of the cheetah-velocity task the authors' code builds on):

    r_t = −|v_x − v_g| − 0.05 ‖a_t‖²      (a_t the commanded action, a disabled joint's included)

with v_x the torso's forward velocity and v_g the target speed: from the schedule where the reward
changes (`speed_aep`, `wind_speed_aep`) and a fixed 1.5 m/s (the schedule's mean) elsewhere.

Changes:
- wind (θ^s `wind`): a horizontal force of `wind_scale` · f_w newtons on the torso, against the
  direction of travel (a head wind, −x), through MuJoCo's `xfrc_applied`; kept on through the
  episode and updated at each change point. θ stays f_w, the schedule's value; `wind_scale`
  (default 1, the appendix's f_w read as newtons) is the option `--task-options wind_scale=X`;
- disabled joint (θ^s `disabled_joint`, the actuator index 0-5): one actuator drawn uniformly from
  the factor RNG at each episode gets zero actuation, whatever the action says;
- target speed (θ^r `target_speed`).

Symbolic state (17 dims, as HalfCheetah-v5): qpos without the x position, then qvel.
`info` has `x_velocity` and `torso_pitch` (rad, the state's dim 1; |pitch| > π/2: on its back,
the cheetah's well-known trap), e.g. for `bench.factor_response --info`.
Pixels: the model's `track` camera, which follows the torso.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from pixel_fans.envs import schedules as sch
from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.rendering import MujocoCamera, MujocoScene, check_camera

MODEL_PATH = os.path.join(os.path.dirname(gym.__file__), "envs", "mujoco", "assets",
                          "half_cheetah.xml")
FRAME_SKIP = 5
EPISODE_LENGTH = 50
DEFAULT_TARGET_SPEED = 1.5
CONTROL_COST = 0.05
DEFAULT_DEGREE = 0.5
"""w of the wind + target-speed schedule (C.1: 0.5; Fig. A5 varies it)."""
RESET_NOISE = 0.1
JOINTS = ("rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")
STATE_NAMES = tuple(f"q_{j}" for j in JOINTS) + tuple(f"v_{j}" for j in ("rootx", *JOINTS))


def _wind_schedule(variant: str) -> sch.FactorSchedule:
    if variant == "wind_cont":
        return sch.FactorSchedule(("wind",), sch.CONTINUOUS,
                                  lambda i, t, rng: {"wind": sch.wind_continuous(t)},
                                  "f_w = 10 + 10 sin(0.005 t)")
    if variant == "wind_wep":
        return sch.FactorSchedule(("wind",), sch.WITHIN_EPISODE,
                                  lambda i, t, rng: {"wind": sch.wind_within(t)},
                                  "f_w = 10 + 10 sin(0.4 floor(t/10))", interval=10)
    across = {
        "wind_aep": (sch.wind_across_sine, "f_w = 10 + 10 sin(0.5 i)"),
        "wind_aep_damping": (sch.wind_across_damping,
                             "f_w = 10 + 3 * 1.01^(-ceil(i/10)) sin(0.5 i)"),
        "wind_aep_linear": (sch.wind_across_linear, "f_w = 5 + 0.02 |i - 1500|"),
    }
    formula, text = across[variant]
    return sch.FactorSchedule(("wind",), sch.ACROSS_EPISODE,
                              lambda i, t, rng: {"wind": formula(i)}, text)


def cheetah_schedules(variant: str, degree: float = DEFAULT_DEGREE) -> tuple[
        tuple[sch.FactorSchedule, ...], tuple[str, ...], tuple[str, ...]]:
    """`(schedules, θ^s names, θ^r names)` of a Half-Cheetah variant."""
    if variant.startswith("wind_") and variant != "wind_speed_aep":
        return (_wind_schedule(variant),), ("wind",), ()
    if variant == "joint_aep":
        joint = sch.FactorSchedule(
            ("disabled_joint",), sch.ACROSS_EPISODE,
            lambda i, t, rng: {"disabled_joint": int(rng.integers(len(JOINTS) - 2))},
            "one of the 6 actuators, uniform, per episode")
        return (joint,), ("disabled_joint",), ()
    if variant == "speed_aep":
        speed = sch.FactorSchedule(("target_speed",), sch.ACROSS_EPISODE,
                                   lambda i, t, rng: {"target_speed": sch.cheetah_target_speed(i)},
                                   "v_g = 1.5 + 1.5 sin(0.2 i)")
        return (speed,), (), ("target_speed",)
    if variant == "wind_speed_aep":
        def both(i: int, t: int, rng: np.random.Generator) -> dict[str, float]:
            wind, speed = sch.cheetah_wind_and_speed(i, degree)
            return {"wind": wind, "target_speed": speed}

        text = f"f_w = 10 + 10 sin({degree} i), v_g = 1.5 + 1.5 sin({degree} i)"
        schedule = sch.FactorSchedule(("wind", "target_speed"), sch.ACROSS_EPISODE, both, text)
        return (schedule,), ("wind",), ("target_speed",)
    raise ValueError(f"unknown Half-Cheetah variant {variant!r}")


class HalfCheetahTask(NonStationaryEnv):
    """Half-Cheetah with one of the changes of C.1 (see the module docstring)."""

    state_names = STATE_NAMES

    def __init__(
        self,
        *,
        variant: str,
        degree: float = DEFAULT_DEGREE,
        wind_scale: float = 1.0,
        episode_length: int = EPISODE_LENGTH,
        pixels: bool = False,
        image_size: int = 64,
        frame_stack: int = 4,
        camera: str | None = None,
        fast_render: bool = True,
        render_mode: str | None = "rgb_array",
    ) -> None:
        schedules, theta_s, theta_r = cheetah_schedules(variant, degree)
        if wind_scale < 0:
            raise ValueError(f"wind_scale must be >= 0, got {wind_scale}")
        if wind_scale != 1.0 and "wind" not in theta_s:
            raise ValueError(f"wind_scale applies to the wind tasks; {variant} has no wind")
        if degree != DEFAULT_DEGREE and variant != "wind_speed_aep":
            raise ValueError("degree applies to half_cheetah_wind_speed_aep only")
        self.variant = variant
        self.wind_scale = float(wind_scale)
        self.model = mujoco.MjModel.from_xml_path(MODEL_PATH)
        self.data = mujoco.MjData(self.model)
        self._torso = self.model.body("torso").id
        self._init_qpos = self.data.qpos.copy()
        self._camera_name = camera or "track"
        check_camera(self.model, self._camera_name)
        self._fast_render = fast_render
        self._cameras: dict[int, MujocoCamera] = {}
        self._disabled: int | None = None
        low, high = self.model.actuator_ctrlrange.T.astype(np.float32)
        super().__init__(
            schedules=schedules,
            theta_s_names=theta_s,
            theta_r_names=theta_r,
            episode_length=episode_length,
            action_space=gym.spaces.Box(low, high, dtype=np.float32),
            pixels=pixels,
            image_size=image_size,
            frame_stack=frame_stack,
            render_mode=render_mode,
        )

    @property
    def target_speed(self) -> float:
        return self.theta.get("target_speed", DEFAULT_TARGET_SPEED)

    def _reset_sim(self, rng: np.random.Generator) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._init_qpos + rng.uniform(-RESET_NOISE, RESET_NOISE, self.model.nq)
        self.data.qvel[:] = RESET_NOISE * rng.standard_normal(self.model.nv)
        mujoco.mj_forward(self.model, self.data)

    def _apply_theta(self, theta: Mapping[str, float]) -> None:
        self.data.xfrc_applied[self._torso, 0] = -self.wind_scale * theta.get("wind", 0.0)
        self._disabled = int(theta["disabled_joint"]) if "disabled_joint" in theta else None

    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        applied = action.copy()
        if self._disabled is not None:
            applied[self._disabled] = 0.0
        self.data.ctrl[:] = applied
        x_before = float(self.data.qpos[0])
        mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)
        velocity = (float(self.data.qpos[0]) - x_before) / (self.model.opt.timestep * FRAME_SKIP)
        # The cost is on the command: charged on the applied action, the disabled joint would be
        # free, and the reward would read θ^s given (s, a) although no reward factor is declared.
        reward = -abs(velocity - self.target_speed) - CONTROL_COST * float(np.sum(action**2))
        return reward, {"x_velocity": velocity, "torso_pitch": float(self.data.qpos[2]),
                        "target_speed": self.target_speed, "applied_action": applied}

    def _state(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[1:], self.data.qvel])

    def _render_frame(self, image_size: int) -> np.ndarray:
        if image_size not in self._cameras:
            self._cameras[image_size] = MujocoCamera(self.model, image_size, self._camera_name,
                                                     fast=self._fast_render)
        return self._cameras[image_size].render(self.data)

    def mujoco_scene(self) -> MujocoScene:
        return MujocoScene(self.model, FRAME_SKIP, self._camera_name)

    def _mujoco_data(self) -> mujoco.MjData:
        return self.data

    def close(self) -> None:
        for camera in self._cameras.values():
            camera.close()
        self._cameras.clear()
        super().close()
