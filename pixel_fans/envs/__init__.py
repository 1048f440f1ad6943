"""FANS-RL tasks as gymnasium envs with symbolic and off-screen-rendered pixel observations.

Importing this package picks an off-screen GL backend for MuJoCo (EGL, else OSMesa) unless
`MUJOCO_GL` is already set; it must happen before MuJoCo is first imported.
"""

from pixel_fans.envs.rendering import select_gl_backend

GL_BACKEND = select_gl_backend()

from pixel_fans.envs.registry import (  # noqa: E402  (after the backend choice, on purpose)
    TASKS,
    MissingSuite,
    TaskEntry,
    UnknownTask,
    env_factory,
    get_task,
    make_env,
    task_names,
)
from pixel_fans.envs.spec import EnvSpec  # noqa: E402

__all__ = [
    "GL_BACKEND",
    "TASKS",
    "EnvSpec",
    "MissingSuite",
    "TaskEntry",
    "UnknownTask",
    "env_factory",
    "get_task",
    "make_env",
    "task_names",
]
