"""The Minitaur quadruped in pybullet: robot, leg model and DC motor model, on one physics client.

A port of the parts of `pybullet_envs/bullet/minitaur.py` and `motor.py` (pybullet 3.2.7) that the
FANS-RL task uses, so that the task needs neither the old `gym` package nor `pkg_resources`
that `pybullet_envs` imports. What is kept is pybullet's default `MinitaurBulletEnv` robot:
self-collision on, the accurate DC motor model (position commands turned into torques through
PWM, back-EMF and the current-torque table, kp = 1.0, kd = 0.02), the leg model action mapping
and the knee point-to-point constraints. What is left out: motor overheat shutdown (a hidden
state the observation does not show), the velocity limit (infinite by default) and pybullet's
env randomiser (it would randomise the masses that the change schedule owns).

Every pybullet call passes `physicsClientId`, so each env owns a private DIRECT client and several
envs live in one process.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np
import pybullet as p
import pybullet_data

NUM_MOTORS = 8
NUM_LEGS = 4
BASE_LINK_ID = -1
INIT_POSITION = (0.0, 0.0, 0.2)
INIT_ORIENTATION = (0.0, 0.0, 0.0, 1.0)
KNEE_CONSTRAINT_POINT_RIGHT = (0.0, 0.005, 0.2)
KNEE_CONSTRAINT_POINT_LEFT = (0.0, 0.01, 0.2)
KNEE_ANGLE = -2.1834
LEG_POSITION = ("front_left", "back_left", "front_right", "back_right")
MOTOR_NAMES = tuple(f"motor_{leg}{side}_joint" for leg in LEG_POSITION for side in "LR")
MOTOR_DIRECTION = np.array([-1, -1, -1, -1, 1, 1, 1, 1], dtype=np.float64)
URDF_PATH = os.path.join(pybullet_data.getDataPath(), "quadruped", "minitaur.urdf")

# DC motor model (pybullet_envs/bullet/motor.py).
MOTOR_KP = 1.0
MOTOR_KD = 0.02
MOTOR_VOLTAGE = 16.0
MOTOR_RESISTANCE = 0.186
MOTOR_TORQUE_CONSTANT = 0.0954
VOLTAGE_CLIPPING = 50.0
OBSERVED_TORQUE_LIMIT = 5.7
CURRENT_TABLE = np.array([0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
TORQUE_TABLE = np.array([0.0, 1.0, 1.9, 2.45, 3.0, 3.25, 3.5])

# pybullet's fall test: the base's up axis below this cosine to the world's, or the base too low.
FALLEN_UP_COSINE = 0.85
FALLEN_HEIGHT = 0.13


def motor_torques(
    commands: np.ndarray, angles: np.ndarray, velocities: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position commands `(8,)` → (actual torque, torque the sensor reports), both `(8,)`.

    PD on the angle error gives a PWM duty in [−1, 1]; the net voltage after back-EMF sets the
    current, and the empirical current-torque table saturates the torque (motor.py).
    """
    pwm = np.clip(-MOTOR_KP * (angles - commands) - MOTOR_KD * velocities, -1.0, 1.0)
    observed = np.clip(
        MOTOR_TORQUE_CONSTANT * pwm * MOTOR_VOLTAGE / MOTOR_RESISTANCE,
        -OBSERVED_TORQUE_LIMIT,
        OBSERVED_TORQUE_LIMIT,
    )
    voltage = np.clip(
        pwm * MOTOR_VOLTAGE - MOTOR_TORQUE_CONSTANT * velocities, -VOLTAGE_CLIPPING,
        VOLTAGE_CLIPPING,
    )
    current = voltage / MOTOR_RESISTANCE
    actual = np.sign(current) * np.interp(np.abs(current), CURRENT_TABLE, TORQUE_TABLE)
    return actual, observed


def leg_model_to_motor_angles(action: np.ndarray) -> np.ndarray:
    """Leg-model action `(8,)` in [−1, 1] → eight desired motor angles (rad), as pybullet does.

    `action[0:4]` extend the four legs (front-left, back-left, front-right, back-right) and
    `action[4:8]` swing them forward or backward; each leg's two motors get the swing plus or
    minus the extension around π − 1.5·π/4 (the offset keeps the leg away from its singularity).
    """
    quarter_pi = math.pi / 4.0
    angles = np.empty(NUM_MOTORS, dtype=np.float64)
    for i in range(NUM_MOTORS):
        leg = i // 2
        swing = -quarter_pi * (action[leg + NUM_LEGS] + 1.5)
        extension = (-1) ** i * quarter_pi * action[leg]
        if i >= NUM_LEGS:
            extension = -extension
        angles[i] = math.pi + swing + extension
    return angles


class RobotSnapshot(NamedTuple):
    """The robot's full kinematic state, as plain tuples (see `MinitaurRobot.snapshot`)."""

    base_position: tuple[float, ...]
    base_orientation: tuple[float, ...]
    base_linear_velocity: tuple[float, ...]
    base_angular_velocity: tuple[float, ...]
    joint_positions: tuple[float, ...]
    joint_velocities: tuple[float, ...]


class MinitaurRobot:
    """One Minitaur loaded into physics client `client` (the world must already exist).

    Motor angles, velocities and torques are in the motor frame (pybullet's `MOTOR_DIRECTION`
    applied), in the order of `MOTOR_NAMES`.
    """

    def __init__(self, client: int, self_collision: bool = True) -> None:
        self.client = client
        flags = p.URDF_USE_SELF_COLLISION if self_collision else 0
        self.body = p.loadURDF(URDF_PATH, INIT_POSITION, flags=flags, physicsClientId=client)
        self.joint_ids = {
            p.getJointInfo(self.body, j, physicsClientId=client)[1].decode(): j
            for j in range(p.getNumJoints(self.body, physicsClientId=client))
        }
        self.motor_ids = [self.joint_ids[name] for name in MOTOR_NAMES]
        info = p.getDynamicsInfo(self.body, BASE_LINK_ID, physicsClientId=client)
        self.nominal_base_mass = float(info[0])
        self.nominal_base_inertia = np.asarray(info[2], dtype=np.float64)
        self.observed_torques = np.zeros(NUM_MOTORS)
        self._reset_pose()

    def _reset_pose(self) -> None:
        """Put the legs in pybullet's folded start pose, tie the knees, free the default motors."""
        half_pi = math.pi / 2.0
        for leg_id, leg in enumerate(LEG_POSITION):
            for k, side in enumerate("LR"):
                direction = MOTOR_DIRECTION[2 * leg_id + k]
                motor = self.joint_ids[f"motor_{leg}{side}_joint"]
                knee = self.joint_ids[f"knee_{leg}{side}_link"]
                p.resetJointState(self.body, motor, direction * half_pi, targetVelocity=0,
                                  physicsClientId=self.client)
                p.resetJointState(self.body, knee, direction * KNEE_ANGLE, targetVelocity=0,
                                  physicsClientId=self.client)
                for joint in (motor, knee):
                    p.setJointMotorControl2(self.body, joint, p.VELOCITY_CONTROL, targetVelocity=0,
                                            force=0, physicsClientId=self.client)
            p.createConstraint(
                self.body, self.joint_ids[f"knee_{leg}R_link"],
                self.body, self.joint_ids[f"knee_{leg}L_link"],
                p.JOINT_POINT2POINT, [0, 0, 0], KNEE_CONSTRAINT_POINT_RIGHT,
                KNEE_CONSTRAINT_POINT_LEFT, physicsClientId=self.client,
            )

    # --- commands ------------------------------------------------------------------------------

    def apply_motor_angles(self, commands: np.ndarray) -> float:
        """Drive the motors toward `commands` `(8,)` (rad) for the next simulation substep.

        Returns the mechanical power |τ · q̇| (W) of the torques applied, for the energy cost.
        """
        states = p.getJointStates(self.body, self.motor_ids, physicsClientId=self.client)
        angles = np.array([s[0] for s in states]) * MOTOR_DIRECTION
        velocities = np.array([s[1] for s in states]) * MOTOR_DIRECTION
        actual, self.observed_torques = motor_torques(commands, angles, velocities)
        p.setJointMotorControlArray(
            self.body, self.motor_ids, p.TORQUE_CONTROL,
            forces=(actual * MOTOR_DIRECTION).tolist(), physicsClientId=self.client,
        )
        return float(abs(np.dot(actual, velocities)))

    def snapshot(self) -> RobotSnapshot:
        """Base pose and velocity and every joint's position and velocity, to start from later."""
        position, orientation = self.base_pose()
        linear, angular = p.getBaseVelocity(self.body, physicsClientId=self.client)
        joints = range(p.getNumJoints(self.body, physicsClientId=self.client))
        states = p.getJointStates(self.body, list(joints), physicsClientId=self.client)
        return RobotSnapshot(
            tuple(position), tuple(orientation), tuple(linear), tuple(angular),
            tuple(s[0] for s in states), tuple(s[1] for s in states),
        )

    def restore(self, snapshot: RobotSnapshot) -> None:
        """Write `snapshot` into this (freshly loaded) robot."""
        p.resetBasePositionAndOrientation(self.body, snapshot.base_position,
                                          snapshot.base_orientation, physicsClientId=self.client)
        p.resetBaseVelocity(self.body, snapshot.base_linear_velocity,
                            snapshot.base_angular_velocity, physicsClientId=self.client)
        for joint, (q, qd) in enumerate(zip(snapshot.joint_positions, snapshot.joint_velocities,
                                            strict=True)):
            p.resetJointState(self.body, joint, q, targetVelocity=qd, physicsClientId=self.client)

    def set_base_mass_scale(self, scale: float) -> None:
        """Make the base (torso) `scale` × its URDF mass; the inertia scales with it.

        Scaling the inertia too keeps the torso's shape (a denser body), so the mass factor does
        not also change how the torso's weight is spread.
        """
        if scale <= 0:
            raise ValueError(f"mass scale must be positive, got {scale}")
        p.changeDynamics(
            self.body, BASE_LINK_ID, mass=self.nominal_base_mass * scale,
            localInertiaDiagonal=(self.nominal_base_inertia * scale).tolist(),
            physicsClientId=self.client,
        )

    # --- readings ------------------------------------------------------------------------------

    def base_mass(self) -> float:
        """The base mass the simulator holds now (kg)."""
        return float(p.getDynamicsInfo(self.body, BASE_LINK_ID, physicsClientId=self.client)[0])

    def motor_angles(self) -> np.ndarray:
        """Motor angles `(8,)` (rad)."""
        states = p.getJointStates(self.body, self.motor_ids, physicsClientId=self.client)
        return np.array([s[0] for s in states]) * MOTOR_DIRECTION

    def motor_velocities(self) -> np.ndarray:
        """Motor velocities `(8,)` (rad/s)."""
        states = p.getJointStates(self.body, self.motor_ids, physicsClientId=self.client)
        return np.array([s[1] for s in states]) * MOTOR_DIRECTION

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Base position `(3,)` (m) and orientation quaternion `(4,)` (x, y, z, w)."""
        position, orientation = p.getBasePositionAndOrientation(
            self.body, physicsClientId=self.client
        )
        return np.asarray(position), np.asarray(orientation)

    def is_fallen(self) -> bool:
        """pybullet's test: the base tilted past acos(0.85) ≈ 32° or lower than 0.13 m."""
        position, orientation = self.base_pose()
        up = p.getMatrixFromQuaternion(orientation.tolist())[6:]
        return bool(up[2] < FALLEN_UP_COSINE or position[2] < FALLEN_HEIGHT)
