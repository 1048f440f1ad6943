"""Sawyer-Peg and Sawyer-Reaching (appendix C.2) on Meta-World 3.1.1's simulator.

Both wrap one Meta-World env each (`peg-insert-side-v3`, `reach-v3`) built without a render mode,
so Meta-World's own `MujocoRenderer` never opens a GL context: frames come from this env's own
`MujocoCamera`, and closing one env leaves the others' scenes intact. Meta-World's goal vector
(`_last_rand_vec`) stays frozen and is written here from the change factor, so Meta-World never
draws from the global numpy RNG. Its `reset()` loops forever when object and goal are too close
(0.1 m peg/box, 0.15 m puck/goal): the fixed object places below keep clear of every goal, and a
goal that breaks this raises instead of hanging.

Coordinates are Meta-World's: robot base at the origin, +y forward, x sideways, z up (table top
z = 0). The appendix writes goals in (forward, sideways, up); both tasks map its forward axis to
Meta-World's y and its sideways axis to Meta-World's x.

Sawyer-Peg (40 steps). The appendix's four goal boxes lie in two forward bands x ∈ (0.44, 0.45) ∪
(0.60, 0.61) and two sideways bands y ∈ (−0.08, −0.07) ∪ (0.07, 0.08) (taken literally they put
the box where the peg spawns); per episode one band of each axis is chosen and a value drawn
uniformly inside it, from the env's factor RNG. r = 1(‖peg head − s^g‖₂ ≤ 0.05), the plain
Euclidean distance of the `pegHead` site (Meta-World's `obj_to_target` doubles y and z; `info` has
both). Meta-World inserts from the side (its hole opens towards +x, the peg points along −x), so
the bands are placed in one of two layouts (`layout=`):

- surround (the default): the four goals surround the peg head's start as C.2's bands surround
  their centre. The head starts at (−0.09, 0.525, 0.205); the goal s^g is the centre of the hole's
  mouth, at x = −0.12 (the box's face 3 cm in front of the head), y = forward (bands 0.44–0.45 and
  0.60–0.61 lie 8 cm either side of 0.525) and z = 0.205 + sideways (the upper boxes float, the
  lower ones stand on the table). Every goal lies 11–12 cm from the start; θ^r = goal_y, goal_z.
- table: Meta-World's own geometry, the box on the table at y = forward, x = −0.30 + sideways
  (Meta-World's box range is x ∈ [−0.35, −0.25], y ∈ [0.40, 0.70]), the goal its hole site
  box + (0.03, 0, 0.13), 7 cm inside the box; the head starts at (−0.09, 0.525, 0.127), 13–27 cm
  from the goals, all of them on one side. θ^r = goal_x, goal_y, goal_z.

docs/sawyer_peg.md measures both (a random policy's success per band, the Oracle learning).

The episode starts with the peg in the gripper, as in the appendix: before the first step, and
counted in neither the episode length nor the global step, a goal-independent pre-roll of
Meta-World steps (not rendered) closes the gripper on the peg, which lies across the table at
(0.015, 0.525) — clear of every box — and lifts it until its head is at the start height. Every
episode starts from the same state. `SawyerPegTask.scripted_action`, the project's oracle
controller, scores within 9 steps (surround) or 20–26 steps (table) in all four bands; in the
table layout Meta-World's expert `SawyerPegInsertionSideV3Policy` first scores after 20 steps
(nearest band) to 39–43 (far sideways and far forward), so it often misses the 40-step window.

Sawyer-Reaching (150 steps, θ^r = goal_x, goal_y, goal_z): goal = centre + offset, the offset
C.2's s^g_i = [0.1 |cos(0.2 i)|, 0.1 sin(0.5 i), 0.2] in (forward, sideways, up) and the centre
(0, 0.75, 0) on the table, so goals lie at x ∈ [−0.1, 0.1], y ∈ [0.75, 0.85], z = 0.2 (Meta-World's
reach goals: x ∈ [−0.1, 0.1], y ∈ [0.8, 0.9], z ∈ [0.05, 0.3]; the hand starts at (0, 0.6, 0.2)).
Reward r = −‖hand − goal‖₂, the hand being the state's hand_x, hand_y, hand_z. The goal's red
marker is hidden in pixels (it would show the hidden factor θ^r); `show_goal=True` draws it.
Both tasks take `episode_length` (40 and 150 by default).

Symbolic state (18 dims, both tasks; names in `state_names`): from Meta-World's 39-dim observation,
the current frame's hand xyz, gripper opening and object pose (xyz, quaternion xyzw; the object is
the peg's grasp point or the reach puck), then the previous frame's hand xyz, gripper and object
xyz (velocity information). Its padding and the goal (the latent change factor) are dropped.

Pixels: the `corner` camera, rotated 180° (Meta-World's corner cameras are mounted upside down),
shows the arm, the peg and the box; `camera=` takes any Meta-World camera name.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from metaworld.env_dict import ALL_V3_ENVIRONMENTS

from pixel_fans.envs import schedules as sch
from pixel_fans.envs.base import NonStationaryEnv
from pixel_fans.envs.rendering import MujocoCamera, MujocoScene, check_camera

GOAL_NAMES = ("goal_x", "goal_y", "goal_z")
FLIPPED_CAMERAS = ("corner", "corner2", "corner3", "corner4")
# Meta-World observation indices kept in the symbolic state (see the module docstring).
STATE_INDEX = np.r_[0:11, 18:25]

PEG_FORWARD_BANDS = ((0.44, 0.45), (0.60, 0.61))
"""Appendix x ranges; Meta-World box y."""
PEG_SIDEWAYS_BANDS = ((-0.08, -0.07), (0.07, 0.08))
"""Appendix y ranges; Meta-World box x − PEG_BOX_CENTRE_X."""
PEG_BOX_CENTRE_X = -0.30
"""The table layout's box x at sideways 0 (the middle of Meta-World's box range)."""
HOLE_OFFSET = np.array([0.03, 0.0, 0.13])
"""Meta-World's hole site (its target, 7 cm inside the box) relative to the box."""
PEG_EPISODE_LENGTH = 40
SUCCESS_RADIUS = 0.05
"""Both tasks' success distance (the appendix's peg reward radius)."""
PEG_START = np.array([0.015, 0.525, 0.02])
"""Where the peg lies before the pre-roll grasps it (its body centre)."""
GRASP_HAND = PEG_START + np.array([0.03, 0.0, 0.045])
"""Hand position at reset: over the peg's grasp site, fingers open around it."""
GRASP_MOCAP_Z = 0.05
"""Mocap height while the fingers close (Meta-World's lowest; the expert grasps this low too)."""
LIFT_MOCAP_Z = 0.17
"""Mocap height that puts the grasped peg's head at the hole's height (0.13)."""
PREROLL_CLOSE, PREROLL_LIFT = 16, 18
MOCAP_SAG = np.array([0.0, 0.0, 0.005])
"""How far the hand hangs below its mocap set point at rest (gravity against the weld)."""
HOLE_FACE = 0.07
"""The box's face lies this far in front of (+x of) the hole site."""
HOLE_MOUTH = HOLE_OFFSET + np.array([HOLE_FACE, 0.0, 0.0])
"""The centre of the hole's opening on the box's face, relative to the box."""
PEG_LAYOUTS = ("surround", "table")
PEG_REWARDS = ("shaped", "indicator")
SURROUND_HEAD = np.array([-0.09, 0.525, 0.205])
"""Surround layout: where the grasped peg's head starts, the centre of the four goals."""
SURROUND_GAP = 0.03
"""Surround layout: the box's face lies this far in front of (−x of) the peg head's start."""
SURROUND_MOUTH_X = SURROUND_HEAD[0] - SURROUND_GAP
"""Surround layout: every goal's x (the hole's mouth), so not a change factor."""
LIFT_MOCAP_Z_SURROUND = LIFT_MOCAP_Z + SURROUND_HEAD[2] - HOLE_OFFSET[2]
PREROLL_LIFT_SURROUND = PREROLL_LIFT + 8
"""8 more steps for the 7.5 cm more of lift (the mocap moves at most 1 cm a step)."""

REACH_CENTRE = np.array([0.0, 0.75, 0.0])
REACH_PUCK = np.array([0.0, 0.55, 0.02])
"""Reach's puck (unused by the task) stays ≥ 0.2 m from every goal."""
REACH_EPISODE_LENGTH = 150


def _state_names(obj: str) -> tuple[str, ...]:
    current = ("hand_x", "hand_y", "hand_z", "gripper", f"{obj}_x", f"{obj}_y", f"{obj}_z",
               f"{obj}_qx", f"{obj}_qy", f"{obj}_qz", f"{obj}_qw")
    previous = ("hand_x", "hand_y", "hand_z", "gripper", f"{obj}_x", f"{obj}_y", f"{obj}_z")
    return current + tuple(f"prev_{name}" for name in previous)


def sample_peg_goal(rng: np.random.Generator, layout: str = "surround") -> np.ndarray:
    """One episode's goal xyz from the four mapped bands, drawn with `rng` only: the hole's
    mouth around the peg head's start (surround) or Meta-World's hole site (table)."""
    forward_band, sideways_band = rng.integers(0, 2, size=2)
    forward = rng.uniform(*PEG_FORWARD_BANDS[forward_band])
    sideways = rng.uniform(*PEG_SIDEWAYS_BANDS[sideways_band])
    if layout == "surround":
        return np.array([SURROUND_MOUTH_X, forward, SURROUND_HEAD[2] + sideways])
    return np.array([PEG_BOX_CENTRE_X + sideways, forward, 0.0]) + HOLE_OFFSET


def peg_box(goal: np.ndarray, layout: str = "surround") -> np.ndarray:
    """The box position whose hole's mouth (surround) or hole site (table) is at `goal`."""
    return np.asarray(goal, dtype=np.float64) - (HOLE_MOUTH if layout == "surround"
                                                 else HOLE_OFFSET)


def reach_goal(episode: int) -> np.ndarray:
    """C.2's reach goal of episode i in Meta-World's frame (centre + mapped offset)."""
    forward, sideways, up = sch.reach_goal_offset(episode)
    return REACH_CENTRE + np.array([sideways, forward, up])


def _goal_schedule(goal: Callable[[int, np.random.Generator], np.ndarray], formula: str,
                   names: tuple[str, ...] = GOAL_NAMES) -> sch.FactorSchedule:
    """θ^r = the goal's coordinates `names` (of goal_x, goal_y, goal_z) per episode."""
    index = [GOAL_NAMES.index(name) for name in names]
    return sch.FactorSchedule(
        names, sch.ACROSS_EPISODE,
        lambda i, t, rng: dict(zip(names, goal(i, rng)[index], strict=True)), formula)


class _SawyerTask(NonStationaryEnv):
    """What both Meta-World tasks share: the wrapped env, the state, the camera, closing."""

    env_name = ""
    default_camera = "corner"

    def __init__(self, *, schedule: sch.FactorSchedule, episode_length: int, obj: str,
                 obj_start: np.ndarray, pixels: bool, image_size: int, frame_stack: int,
                 camera: str | None, fast_render: bool, action_dim: int = 4) -> None:
        # No render_mode: Meta-World's MujocoRenderer then never builds a viewer (GL context).
        self._mw = ALL_V3_ENVIRONMENTS[self.env_name]()
        self._mw._set_task_called = True
        self._mw._freeze_rand_vec = True  # goals come from θ, never from np.random
        self._mw._partially_observable = True
        self._mw.max_path_length = 2**31  # the episode length is ours; pre-roll steps add up
        # The object's free joint starts where the task puts it, so nothing the hand meets while
        # Meta-World's reset moves it depends on the previous episode or on the goal.
        self._mw.model.qpos0[9:12] = obj_start
        self._obs = np.zeros(39)
        self._goal = np.zeros(3)
        self._camera_name = camera or self.default_camera
        check_camera(self._mw.model, self._camera_name)
        self._fast_render = fast_render
        self._camera: MujocoCamera | None = None
        self.state_names = _state_names(obj)
        super().__init__(
            schedules=(schedule,), theta_s_names=(), theta_r_names=schedule.names,
            episode_length=episode_length,
            action_space=gym.spaces.Box(-1.0, 1.0, (action_dim,), np.float32),
            pixels=pixels, image_size=image_size, frame_stack=frame_stack)

    def _mw_reset(self, rand_vec: np.ndarray) -> np.ndarray:
        """Meta-World's reset with our goal vector, done once instead of twice.

        Meta-World's `reset()` runs `reset_model` before and after `mj_resetData`; only the second
        pass counts, so this runs that one (the goal is placed first, as the first pass would).
        """
        self._mw._last_rand_vec = rand_vec
        self._mw.curr_path_length = 0
        self._place_goal()
        mujoco.mj_resetData(self._mw.model, self._mw.data)
        obs = self._mw.reset_model()
        obs[18:36] = obs[:18]
        self._mw._prev_obs = obs[:18].copy()
        return obs

    def _goal_of(self, theta: Mapping[str, float]) -> np.ndarray:
        return np.array([theta[name] for name in GOAL_NAMES], dtype=np.float64)

    def _place_goal(self) -> None:
        """Put `self._goal` into the scene (the goal site; the peg task also moves the box)."""
        self._mw._target_pos = self._goal.copy()
        self._mw.model.site("goal").pos = self._goal

    def _apply_theta(self, theta: Mapping[str, float]) -> None:
        self._goal = self._goal_of(theta)
        self._place_goal()
        mujoco.mj_forward(self._mw.model, self._mw.data)

    def _mocap_action(self, hand_target: np.ndarray) -> np.ndarray:
        """The xyz action that moves the mocap (the hand's set point) straight to `hand_target`."""
        delta = hand_target - self._mw.data.mocap_pos[0]
        return np.clip(delta / self._mw.action_scale, -1.0, 1.0)

    def _state(self) -> np.ndarray:
        return self._obs[STATE_INDEX].astype(np.float32)

    def _task_info(self) -> dict[str, Any]:
        return {"goal": self._goal.copy()}

    def _render_frame(self, image_size: int) -> np.ndarray:
        if self._camera is None or self._camera.image_size != image_size:
            if self._camera is not None:
                self._camera.close()
            self._camera = MujocoCamera(self._mw.model, image_size, self._camera_name,
                                        fast=self._fast_render,
                                        flip=self._camera_name in FLIPPED_CAMERAS)
        return self._camera.render(self._mw.data)

    def mujoco_scene(self) -> MujocoScene:
        return MujocoScene(self._mw.model, self._mw.frame_skip, self._camera_name)

    def _mujoco_data(self) -> mujoco.MjData:
        return self._mw.data

    def close(self) -> None:
        """Free this env's camera and Meta-World env only (idempotent)."""
        if self._camera is not None:
            self._camera.close()
            self._camera = None
        self._mw.close()
        super().close()


class SawyerPegTask(_SawyerTask):
    """Sawyer-Peg: insert the grasped peg into a box whose place changes at each episode."""

    env_name = "peg-insert-side-v3"

    def __init__(self, *, pixels: bool = False, image_size: int = 64, frame_stack: int = 4,
                 camera: str | None = None, fast_render: bool = True,
                 episode_length: int = PEG_EPISODE_LENGTH, layout: str = "surround",
                 reward: str = "shaped", hold_peg: bool = True) -> None:
        for name, value, allowed in (("layout", layout, PEG_LAYOUTS),
                                     ("reward", reward, PEG_REWARDS)):
            if value not in allowed:
                raise ValueError(f"sawyer_peg's {name} is {value!r}: use one of "
                                 f"{', '.join(allowed)} (--task-options {name}=...)")
        self.layout, self.reward, self.hold_peg = layout, reward, hold_peg
        if layout == "surround":
            schedule = _goal_schedule(
                lambda i, rng: sample_peg_goal(rng, layout),
                "hole mouth = (-0.12, U(band x), 0.205 + U(band y)) per episode, bands x "
                "(0.44,0.45)|(0.6,0.61), y (-0.08,-0.07)|(0.07,0.08), around the peg head's "
                "start (-0.09, 0.525, 0.205)", names=("goal_y", "goal_z"))
        else:
            schedule = _goal_schedule(
                lambda i, rng: sample_peg_goal(rng, layout),
                "box = (-0.30 + U(band y), U(band x), 0) per episode, bands x (0.44,0.45)|"
                "(0.6,0.61), y (-0.08,-0.07)|(0.07,0.08); goal = box + (0.03, 0, 0.13)")
        super().__init__(schedule=schedule, episode_length=episode_length, obj="peg",
                         obj_start=PEG_START, pixels=pixels, image_size=image_size,
                         frame_stack=frame_stack, camera=camera, fast_render=fast_render,
                         action_dim=3 if hold_peg else 4)

    def _goal_of(self, theta: Mapping[str, float]) -> np.ndarray:
        if self.layout == "table":
            return super()._goal_of(theta)
        return np.array([SURROUND_MOUTH_X, theta["goal_y"], theta["goal_z"]])

    def _place_goal(self) -> None:
        super()._place_goal()
        self._mw.model.body("box").pos = peg_box(self._goal, self.layout)

    def _reset_sim(self, rng: np.random.Generator) -> None:
        self._goal = self._goal_of(self.theta)
        box = peg_box(self._goal, self.layout)
        if np.linalg.norm(PEG_START[:2] - box[:2]) < 0.1:
            raise ValueError(f"box {box} is within 0.1 m of the peg; Meta-World would loop forever")
        self._mw.hand_init_pos = GRASP_HAND.copy()
        obs = self._mw_reset(np.concatenate([PEG_START, box]))
        lift_z, lift_steps = ((LIFT_MOCAP_Z_SURROUND, PREROLL_LIFT_SURROUND)
                              if self.layout == "surround" else (LIFT_MOCAP_Z, PREROLL_LIFT))
        for step in range(PREROLL_CLOSE + lift_steps):
            mocap = GRASP_HAND.copy()
            mocap[2] = lift_z if step >= PREROLL_CLOSE else GRASP_MOCAP_Z
            obs = self._mw.step(np.r_[self._mocap_action(mocap), 1.0])[0]
        self._obs = obs

    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        if self.hold_peg:  # the gripper stays shut on the peg
            action = np.r_[action, 1.0]
        self._obs, _, _, _, mw_info = self._mw.step(action)
        distance = float(np.linalg.norm(self._mw._get_site_pos("pegHead") - self._goal))
        success = distance <= SUCCESS_RADIUS
        info = {"goal": self._goal.copy(), "box": peg_box(self._goal, self.layout),
                "success": success, "peg_to_goal": distance,
                "obj_to_target": float(mw_info["obj_to_target"])}
        return float(success) - (distance if self.reward == "shaped" else 0.0), info

    def _task_info(self) -> dict[str, Any]:
        return {**super()._task_info(), "box": peg_box(self._goal, self.layout)}

    def scripted_action(self) -> np.ndarray:
        """An oracle insertion controller (it reads the goal): for tests and demonstrations.

        It lines the peg head up 2 cm in front of the hole's mouth (y, z within 8 mm; the hole
        leaves 1.5 cm), then pushes it 3 cm past the goal (the mouth, or the table layout's hole
        site); the mocap moves straight to each set point, so the hand does not overshoot.
        """
        head = self._mw._get_site_pos("pegHead")
        hand = self._mw.data.body("hand").xpos
        mouth = peg_box(self._goal, self.layout) + HOLE_MOUTH
        aligned = np.max(np.abs(head[1:] - mouth[1:])) <= 0.008
        entered = head[0] < mouth[0]
        target = (self._goal - np.array([0.03, 0.0, 0.0]) if aligned or entered
                  else mouth + np.array([0.02, 0.0, 0.0]))
        move = self._mocap_action(target + hand - head + MOCAP_SAG)
        return (move if self.hold_peg else np.r_[move, 1.0]).astype(np.float32)


class SawyerReachTask(_SawyerTask):
    """Sawyer-Reaching: move the hand to a goal that follows C.2's periodic schedule."""

    env_name = "reach-v3"

    def __init__(self, *, pixels: bool = False, image_size: int = 64, frame_stack: int = 4,
                 camera: str | None = None, fast_render: bool = True,
                 episode_length: int = REACH_EPISODE_LENGTH, show_goal: bool = False) -> None:
        schedule = _goal_schedule(
            lambda i, rng: reach_goal(i),
            "goal = (0, 0.75, 0) + (0.1 sin(0.5i), 0.1|cos(0.2i)|, 0.2)  [Meta-World x, y, z]")
        super().__init__(schedule=schedule, episode_length=episode_length, obj="puck",
                         obj_start=REACH_PUCK, pixels=pixels, image_size=image_size,
                         frame_stack=frame_stack, camera=camera, fast_render=fast_render)
        if not show_goal:  # the goal is the hidden factor θ^r: its red marker is not drawn
            self._mw.model.site_rgba[self._mw.model.site("goal").id, 3] = 0.0

    def _reset_sim(self, rng: np.random.Generator) -> None:
        self._goal = self._goal_of(self.theta)
        if np.linalg.norm(REACH_PUCK[:2] - self._goal[:2]) < 0.15:
            raise ValueError(f"goal {self._goal} is within 0.15 m of the puck; Meta-World would "
                             "loop forever")
        self._obs = self._mw_reset(np.concatenate([REACH_PUCK, self._goal]))

    def _step_sim(self, action: np.ndarray) -> tuple[float, dict[str, Any]]:
        self._obs = self._mw.step(action)[0]
        distance = float(np.linalg.norm(self._obs[:3] - self._goal))
        info = {"goal": self._goal.copy(), "success": distance <= SUCCESS_RADIUS,
                "hand_to_goal": distance}
        return -distance, info

    def scripted_action(self) -> np.ndarray:
        """An oracle controller that moves the hand straight to the goal (tests, demos).

        The set point is the mocap moved by the hand's error, which makes up for the hand hanging
        behind the mocap when the arm is stretched out.
        """
        error = self._goal - self._obs[:3]
        return np.r_[self._mocap_action(self._mw.data.mocap_pos[0] + error), 0.0].astype(np.float32)
