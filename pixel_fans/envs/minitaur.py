"""Minitaur (pybullet) with a changing torso mass and target speed: FANS-RL appendix C.3.

Variants (registry rows `minitaur_<variant>`), with i the episode and t the global step:

- `mass_cont`: m_t = 1.0 + 0.75 sin(0.005 t), set before every step;
- `mass_wep`: m_t = 1.0 + 0.75 sin(0.3 ⌊t/20⌋), a new value every 20 global steps;
- `mass_speed_aep`: m_i = 1.0 + 0.5 sin(0.5 i) and s_v = 0.3 + 0.2 sin(0.5 i), per episode;
- `speed_aep`: s_v = 0.3 + 0.2 sin(0.5 i) per episode, the mass fixed at 1 (Fig. A3(b), A5(h);
  C.3 writes the speed schedule only in the R+D row, so this takes that one).

θ^s = `mass`: a multiplier of the URDF torso (base link) mass, 3 kg, applied with
`p.changeDynamics` (the inertia scales with it; the legs and motors keep their masses).
θ^r = `target_speed` (m/s) in `mass_speed_aep` and `speed_aep`; elsewhere the target is the fixed
`target_speed` option (0.3 m/s, the mean of the appendix's s_v) and is no change factor. Episodes
last `episode_length` steps (100, the option's default).
`info["target_speed"]` always holds the target in force.

Reward (velocity tracking, not pybullet's distance reward), with v̄ = Δ(base position) / Δt over
the env step (Δt = 0.02 s), E the motor energy Σ |τ · q̇| dt of the step (J) and b the
`alive_bonus` option (1 by default):

    r = b − |v̄_x − v_target| − 0.005 E − 0.1 |v̄_y| − 0.1 |v̄_z|

(pybullet's energy weight; the drift and shake terms are small). Episodes are 100 steps (2 s)
and truncate there; they terminate earlier when the robot falls (pybullet's test: the base's up
axis more than acos(0.85) ≈ 32° from vertical, or the base below 0.13 m). The bonus, like
gymnasium's `healthy_reward`, makes a step upright worth more than the zero after a fall:
with b = 0 every step pays ≤ 0 and a fall ends the losses, which FANS-RL learned on
`mass_cont` (docs/returns.md).

Simulation: pybullet's accurate-motor settings, 0.002 s physics step with 60 solver
iterations, and 10 physics steps per env step (control at 50 Hz; pybullet's env uses 5, which
would make a 100-step episode last 1 s). Actions are pybullet's leg model: 8 values in [−1, 1],
four leg extensions then four leg swings, mapped to motor angles (`minitaur_robot`).
Every episode starts from the same settled stance: `reset` rebuilds the world (a fresh contact
cache, so an episode never depends on the last one; `p.restoreState` does not give that) and
writes the stance recorded once after pybullet's 100-substep settle.

Symbolic state (31): pybullet's standard 28-dim Minitaur observation (8 motor angles, 8 motor
velocities, 8 observed motor torques, base quaternion x, y, z, w) plus v̄ (3), the base velocity
averaged over the last step (zero at reset), so that the reward is a function of the state.

Pixels: `getCameraImage` with `ER_TINY_RENDERER` (CPU); the camera follows the base in x and y at
a fixed height, so the body's bounce and the moving checkered floor show. `fast_render=True`
turns the renderer's shadows off (about 1.6× faster); False draws them.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p
import pybullet_data

from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.minitaur_robot import (
    LEG_POSITION,
    NUM_MOTORS,
    MinitaurRobot,
    RobotSnapshot,
    leg_model_to_motor_angles,
)
from pixel_fans.envs.schedules import (
    ACROSS_EPISODE,
    CONTINUOUS,
    WITHIN_EPISODE,
    FactorSchedule,
    minitaur_mass_and_speed,
    minitaur_mass_continuous,
    minitaur_mass_within,
    minitaur_speed,
)

VARIANTS = ("mass_cont", "mass_wep", "mass_speed_aep", "speed_aep")
EPISODE_LENGTH = 100
DEFAULT_TARGET_SPEED = 0.3
SIM_TIME_STEP = 0.002
ACTION_REPEAT = 10
SOLVER_ITERATIONS = 60
SETTLE_SUBSTEPS = 100
GRAVITY = -10.0
ALIVE_BONUS = 1.0
ENERGY_WEIGHT = 0.005
DRIFT_WEIGHT = 0.1
SHAKE_WEIGHT = 0.1

# name -> (distance m, yaw deg, pitch deg, target height m) of a camera following the base.
CAMERAS: dict[str, tuple[float, float, float, float]] = {
    "track": (1.0, 0.0, -30.0, 0.15),  # pybullet's view: from the side, looking down 30°
    "rear": (1.0, -90.0, -25.0, 0.15),  # from behind, looking along the walking direction
}
CAMERA_FOV = 60.0

_MOTOR_LABELS = tuple(f"{leg}_{side}" for leg in LEG_POSITION for side in "LR")
STATE_NAMES: tuple[str, ...] = (
    tuple(f"motor_angle_{m}" for m in _MOTOR_LABELS)
    + tuple(f"motor_velocity_{m}" for m in _MOTOR_LABELS)
    + tuple(f"motor_torque_{m}" for m in _MOTOR_LABELS)
    + ("base_quat_x", "base_quat_y", "base_quat_z", "base_quat_w")
    + ("base_vel_x", "base_vel_y", "base_vel_z")
)


def minitaur_schedules(variant: str) -> tuple[FactorSchedule, tuple[str, ...], tuple[str, ...]]:
    """The schedule of `variant` and its θ^s and θ^r names."""
    if variant == "mass_cont":
        schedule = FactorSchedule(
            ("mass",), CONTINUOUS, lambda i, t, rng: {"mass": minitaur_mass_continuous(t)},
            "m_t = 1.0 + 0.75 sin(0.005 t)",
        )
        return schedule, ("mass",), ()
    if variant == "mass_wep":
        schedule = FactorSchedule(
            ("mass",), WITHIN_EPISODE, lambda i, t, rng: {"mass": minitaur_mass_within(t)},
            "m_t = 1.0 + 0.75 sin(0.3 floor(t/20))", interval=20,
        )
        return schedule, ("mass",), ()
    if variant == "mass_speed_aep":
        schedule = FactorSchedule(
            ("mass", "target_speed"), ACROSS_EPISODE,
            lambda i, t, rng: dict(zip(("mass", "target_speed"), minitaur_mass_and_speed(i),
                                       strict=True)),
            "m_i = 1.0 + 0.5 sin(0.5 i), s_v = 0.3 + 0.2 sin(0.5 i)",
        )
        return schedule, ("mass",), ("target_speed",)
    if variant == "speed_aep":
        schedule = FactorSchedule(
            ("target_speed",), ACROSS_EPISODE,
            lambda i, t, rng: {"target_speed": minitaur_speed(i)}, "s_v = 0.3 + 0.2 sin(0.5 i)",
        )
        return schedule, (), ("target_speed",)
    raise ValueError(f"unknown Minitaur variant {variant!r}; use one of {VARIANTS}")


class MinitaurTask(NonStationaryEnv):
    """The Minitaur tasks of appendix C.3 (see the module docstring)."""

    state_names = STATE_NAMES

    def __init__(
        self,
        variant: str = "mass_cont",
        *,
        pixels: bool = False,
        image_size: int = 64,
        frame_stack: int = 4,
        camera: str | None = None,
        fast_render: bool = True,
        target_speed: float = DEFAULT_TARGET_SPEED,
        episode_length: int = EPISODE_LENGTH,
        alive_bonus: float = ALIVE_BONUS,
        render_mode: str | None = "rgb_array",
    ) -> None:
        schedule, theta_s, theta_r = minitaur_schedules(variant)
        if target_speed != DEFAULT_TARGET_SPEED and "target_speed" in theta_r:
            raise ValueError(f"target_speed is the change factor of {variant}; it sets the fixed "
                             "target of the mass tasks only")
        camera = camera or "track"
        if camera not in CAMERAS:
            raise ValueError(f"unknown Minitaur camera {camera!r}; use one of {sorted(CAMERAS)}")
        self.variant = variant
        self.camera = camera
        self.fast_render = fast_render
        self.fixed_target_speed = float(target_speed)
        self.alive_bonus = float(alive_bonus)
        action_space = gym.spaces.Box(-1.0, 1.0, (NUM_MOTORS,), np.float32)
        super().__init__(
            schedules=(schedule,), theta_s_names=theta_s, theta_r_names=theta_r,
            episode_length=episode_length, action_space=action_space, pixels=pixels,
            image_size=image_size, frame_stack=frame_stack, render_mode=render_mode,
        )
        self.client = p.connect(p.DIRECT)
        self._disconnect = weakref.finalize(self, p.disconnect, physicsClientId=self.client)
        self.robot = self._build_world()
        for _ in range(SETTLE_SUBSTEPS):
            self.robot.apply_motor_angles(np.full(NUM_MOTORS, np.pi / 2))
            p.stepSimulation(physicsClientId=self.client)
        self._stance: RobotSnapshot = self.robot.snapshot()
        self._base_velocity = np.zeros(3)
        self._fallen = False

    # --- simulator ---------------------------------------------------------------------------

    def _build_world(self) -> MinitaurRobot:
        """Empty the client and load the plane and a robot in pybullet's start pose."""
        cid = self.client
        p.resetSimulation(physicsClientId=cid)
        p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, physicsClientId=cid)
        p.setTimeStep(SIM_TIME_STEP, physicsClientId=cid)
        p.setGravity(0, 0, GRAVITY, physicsClientId=cid)
        plane = p.loadURDF(f"{pybullet_data.getDataPath()}/plane.urdf", physicsClientId=cid)
        p.changeVisualShape(plane, -1, rgbaColor=[1, 1, 1, 0.9], physicsClientId=cid)
        return MinitaurRobot(cid)

    def _reset_sim(self, rng: np.random.Generator) -> None:
        # The start is deterministic, as in pybullet's env; rng is not needed.
        self.robot = self._build_world()
        self.robot.restore(self._stance)
        self._base_velocity = np.zeros(3)
        self._fallen = False

    def _apply_theta(self, theta: Mapping[str, float]) -> None:
        self.robot.set_base_mass_scale(theta.get("mass", 1.0))

    def target_speed(self) -> float:
        """The forward speed (m/s) the reward tracks now."""
        return float(self.theta.get("target_speed", self.fixed_target_speed))

    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        commands = leg_model_to_motor_angles(action)
        start, _ = self.robot.base_pose()
        energy = 0.0
        for _ in range(ACTION_REPEAT):
            energy += self.robot.apply_motor_angles(commands) * SIM_TIME_STEP
            p.stepSimulation(physicsClientId=self.client)
        end, _ = self.robot.base_pose()
        self._base_velocity = (end - start) / (SIM_TIME_STEP * ACTION_REPEAT)
        v_x, v_y, v_z = self._base_velocity
        target = self.target_speed()
        reward = (
            self.alive_bonus - abs(v_x - target) - ENERGY_WEIGHT * energy
            - DRIFT_WEIGHT * abs(v_y) - SHAKE_WEIGHT * abs(v_z)
        )
        self._fallen = self.robot.is_fallen()
        info = {"target_speed": target, "forward_velocity": float(v_x), "energy": energy,
                "fallen": self._fallen}
        return float(reward), info

    def _terminated(self) -> bool:
        return self._fallen

    def _task_info(self) -> dict[str, Any]:
        return {"target_speed": self.target_speed()}

    def _state(self) -> np.ndarray:
        _, orientation = self.robot.base_pose()
        return np.concatenate([
            self.robot.motor_angles(), self.robot.motor_velocities(), self.robot.observed_torques,
            orientation, self._base_velocity,
        ])

    def _render_frame(self, image_size: int) -> np.ndarray:
        distance, yaw, pitch, height = CAMERAS[self.camera]
        position, _ = self.robot.base_pose()
        view = p.computeViewMatrixFromYawPitchRoll(
            [float(position[0]), float(position[1]), height], distance, yaw, pitch, 0, 2,
            physicsClientId=self.client,
        )
        projection = p.computeProjectionMatrixFOV(CAMERA_FOV, 1.0, 0.1, 100.0,
                                                  physicsClientId=self.client)
        _, _, rgba, _, _ = p.getCameraImage(
            image_size, image_size, view, projection, shadow=0 if self.fast_render else 1,
            renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
        )
        frame = np.asarray(rgba, dtype=np.uint8).reshape(image_size, image_size, 4)
        return np.ascontiguousarray(frame[:, :, :3])

    def base_mass(self) -> float:
        """The torso mass (kg) the simulator holds now (read back from pybullet)."""
        return self.robot.base_mass()

    def close(self) -> None:
        """Disconnect this env's own physics client (safe to call twice)."""
        self._disconnect()
        super().close()
