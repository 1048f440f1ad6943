"""robosuite Lift with a Sawyer arm whose cube mass changes across episodes (θ^s, dynamics).

Change factor: `cube_mass_scale` = 1 + 0.5 sin(0.5 i) for episode i, so the cube weighs
m_i = m_0 (1 + 0.5 sin(0.5 i)), between 0.5 m_0 and 1.5 m_0 (the amplitude and frequency of the
appendix's Minitaur mass schedule C.3). m_0 is the cube's mass as robosuite builds it: density
1000 kg/m³ times the volume of a cube with half-sides drawn once from U(0.020, 0.022) m by the
robosuite constructor's seed, which is `structure_seed` (default 0: half-sides 0.0213, 0.0205,
0.0201 m, m_0 ≈ 0.0702 kg), so every env of one structure seed has the same cube.
The scale is applied to the MuJoCo model's `body_mass` and `body_inertia` of the cube after each
reset (a uniformly denser cube), then `mj_setConst` refreshes the fields derived from them.

Reward: robosuite's shaped reward (`reward_shaping=True`, `reward_scale=1`): reaching
1 − tanh(10 d) plus 0.25 while grasping, 2.25 once lifted, divided by 2.25, so r ∈ [0, 1].
Controller: robosuite's default for the Sawyer (OSC_POSE arm + gripper), action Box(−1, 1, (7,)).
Control at 20 Hz; 100 steps per episode. No Lift / Sawyer code path imports `mink`: robosuite's
`__init__` only tries `robosuite.examples...mink_controller` (GR1 whole-body IK, not even in the
wheel) inside a guarded import, so the --no-deps install suffices (it logs a warning).

Symbolic state: robosuite's proprio observables then its object observables (joint pos / cos /
sin / vel / acc, eef pos and quats, gripper qpos / qvel; cube pos, cube quat, gripper-to-cube),
60 dims, named `<observable>_<index>`.

Rendering: robosuite's own renderers are off (`has_offscreen_renderer=False`,
`use_camera_obs=False`, `renderer="mujoco"` so no viewer is built); this env owns one
`MujocoCamera` on the raw `mujoco.MjModel` / `MjData`, drawing only robosuite's visual geoms
(group 1; group 0 holds the collision meshes). `mujoco.Renderer` already returns rows top-down,
so the picture is upright without robosuite's opengl/opencv flip.

Seeding: robosuite draws the cube placement and the arm's initial-joint noise from its env's
`rng` (Lift passes the same generator to its placement sampler); both are pointed at the
generator `reset` gives `_reset_sim`, so the global numpy RNG is never used. `hard_reset=False`
keeps one model for the env's life (a hard reset would rebuild it, and the camera with it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import robosuite

from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.rendering import MujocoCamera, MujocoScene
from pixel_fans.envs.schedules import ACROSS_EPISODE, FactorSchedule

DEFAULT_CAMERA = "sideview"
CAMERAS = ("sideview", "frontview", "agentview", "birdview")
CONTROL_FREQ = 20
VISUAL_GEOM_GROUP = 1
PROPRIO_MODALITY = "robot0_proprio"
OBJECT_MODALITY = "object"


def lift_mass_scale(i: int) -> float:
    """The cube's mass relative to m_0 in episode i: 1 + 0.5 sin(0.5 i)."""
    return 1.0 + 0.5 * math.sin(0.5 * i)


def _visual_only() -> mujoco.MjvOption:
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[VISUAL_GEOM_GROUP] = 1
    return option


class RobosuiteLiftTask(NonStationaryEnv):
    """Sawyer Lift with an across-episode cube-mass change (see the module docstring)."""

    def __init__(
        self,
        pixels: bool = False,
        image_size: int = 64,
        frame_stack: int = 4,
        camera: str | None = None,
        fast_render: bool = True,
        *,
        episode_length: int = 100,
        structure_seed: int = 0,
    ) -> None:
        camera = camera or DEFAULT_CAMERA
        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r} for robosuite Lift; use one of {CAMERAS}")
        self.camera = camera
        self.fast_render = fast_render
        self._rs = robosuite.make(
            "Lift",
            robots="Sawyer",
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
            use_object_obs=True,
            reward_shaping=True,
            reward_scale=1.0,
            control_freq=CONTROL_FREQ,
            horizon=episode_length,
            ignore_done=True,  # the base class truncates; robosuite must never refuse a step
            hard_reset=False,
            renderer="mujoco",
            seed=structure_seed,
        )
        observables = self._rs._observables
        self._proprio_keys = [k for k, o in observables.items() if o.modality == PROPRIO_MODALITY]
        self._object_keys = [k for k, o in observables.items() if o.modality == OBJECT_MODALITY]
        self._obs: dict[str, Any] = self._rs.reset()
        self.state_names = tuple(
            f"{key}_{j}"
            for key in self._proprio_keys + self._object_keys
            for j in range(np.size(self._obs[key]))
        )
        self.cube_body_id = int(self._rs.cube_body_id)
        self.nominal_cube_mass = float(self.mj_model.body_mass[self.cube_body_id])
        self._nominal_inertia = self.mj_model.body_inertia[self.cube_body_id].copy()
        self._scratch = mujoco.MjData(self.mj_model)  # mj_setConst works on it, not on the env
        self._camera: MujocoCamera | None = None
        self._closed = False
        low, high = self._rs.action_spec
        super().__init__(
            schedules=(
                FactorSchedule(("cube_mass_scale",), ACROSS_EPISODE,
                               lambda i, t, rng: {"cube_mass_scale": lift_mass_scale(i)},
                               "m_i / m_0 = 1 + 0.5 sin(0.5 i)"),
            ),
            theta_s_names=("cube_mass_scale",),
            theta_r_names=(),
            episode_length=episode_length,
            action_space=gym.spaces.Box(
                low.astype(np.float32), high.astype(np.float32), dtype=np.float32
            ),
            pixels=pixels,
            image_size=image_size,
            frame_stack=frame_stack,
        )

    # --- handles used by tests and benchmarks ---------------------------------------------------

    @property
    def robosuite_env(self) -> Any:
        """The wrapped `robosuite.environments.manipulation.lift.Lift`."""
        return self._rs

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The raw MuJoCo model robosuite simulates."""
        return self._rs.sim.model._model

    @property
    def mj_data(self) -> mujoco.MjData:
        """The raw MuJoCo data robosuite simulates."""
        return self._rs.sim.data._data

    @property
    def cube_mass(self) -> float:
        """The cube's mass now in the model (kg)."""
        return float(self.mj_model.body_mass[self.cube_body_id])

    # --- NonStationaryEnv hooks -------------------------------------------------------------------

    def _reset_sim(self, rng: np.random.Generator) -> None:
        self._rs.rng = rng
        self._rs.placement_initializer.rng = rng
        self._obs = self._rs.reset()

    def _apply_theta(self, theta: Mapping[str, float]) -> None:
        scale = theta["cube_mass_scale"]
        model = self.mj_model
        model.body_mass[self.cube_body_id] = self.nominal_cube_mass * scale
        model.body_inertia[self.cube_body_id] = self._nominal_inertia * scale
        mujoco.mj_setConst(model, self._scratch)

    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        self._obs, reward, _done, _info = self._rs.step(np.asarray(action, dtype=np.float64))
        return float(reward), {"success": bool(self._rs._check_success()), **self._task_info()}

    def _task_info(self) -> dict[str, Any]:
        return {"cube_mass": self.cube_mass}

    def _state(self) -> np.ndarray:
        keys = self._proprio_keys + self._object_keys
        return np.concatenate([np.ravel(self._obs[key]) for key in keys]).astype(np.float32)

    def _render_frame(self, image_size: int) -> np.ndarray:
        if self._camera is None or self._camera.image_size != image_size:
            if self._camera is not None:
                self._camera.close()
            self._camera = MujocoCamera(self.mj_model, image_size, self.camera,
                                        fast=self.fast_render, scene_option=_visual_only())
        return self._camera.render(self.mj_data)

    def mujoco_scene(self) -> MujocoScene:
        substeps = round(self._rs.control_timestep / self._rs.model_timestep)
        return MujocoScene(self.mj_model, substeps, self.camera)

    def _mujoco_data(self) -> mujoco.MjData:
        return self.mj_data

    def close(self) -> None:
        """Free this env's camera and robosuite simulation (idempotent; other envs untouched)."""
        if self._closed:
            return
        self._closed = True
        if self._camera is not None:
            self._camera.close()
            self._camera = None
        self._rs.close()
        super().close()
