"""The task table and `make_env`.

Each row names a task, the class that builds it (imported only when the task is built, so listing
tasks or running symbolic cheetah never imports Meta-World, pybullet or robosuite) and the text
shown by `python -m pixel_fans.envs`. `gym:ID` builds any gymnasium env with a Box action space,
from its vector states or its rendered frames (see `gym_task.py`).
"""

from __future__ import annotations

import ast
import difflib
import functools
import importlib
import inspect
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from pixel_fans.envs.spec import EnvSpec

GYM_PREFIX = "gym:"


class UnknownTask(ValueError):
    """The task name is not in the registry."""


class MissingSuite(ImportError):
    """The simulator suite of a task is not installed."""


RUN_FLAGS = ("pixels", "image_size", "frame_stack", "camera", "fast_render", "render_mode")
"""Constructor arguments that the run's own flags set (and the render mode, which the frame
contract fixes): never task options."""


@dataclass(frozen=True)
class TaskEntry:
    """One row of the task table. Its options and episode length are the constructor's own
    (`constructor_defaults`): the env class is their one source."""

    name: str
    """Registry name, e.g. `half_cheetah_wind_aep`."""
    builder: str
    """`module:Class` of the env, relative to `pixel_fans.envs`."""
    change: str
    """What changes (the change factor, and whether it acts on dynamics D, reward R or agent A)."""
    schedule: str
    """The schedule formula of appendix C (or the project's choice, documented in the module)."""
    pixels_default: bool
    """Whether the paper runs this task from pixels (only Sawyer-Peg)."""
    requires: str
    """The pip distribution the suite needs (named in the error when it is missing)."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Fixed constructor arguments (the variant of a shared env class): not options."""

    @property
    def options(self) -> dict[str, Any]:
        """What `--task-options KEY=VALUE` may set: every constructor argument with a default
        but the run's flags and the row's fixed ones, with its default."""
        return {key: value for key, value in constructor_defaults(self.builder).items()
                if key not in RUN_FLAGS and key not in self.kwargs and value is not REQUIRED}

    @property
    def episode_length(self) -> int:
        """Steps per episode by default (the constructor's `episode_length`)."""
        return int(self.options["episode_length"])


REQUIRED = object()
"""The default of a constructor argument that has none."""


@functools.cache
def constructor_defaults(builder: str) -> dict[str, Any]:
    """The arguments of `module:Class`'s `__init__` and their defaults (`REQUIRED` where there is
    none), read from the module's source: listing the tasks imports no simulator suite. A
    default that names a module constant takes the constant's value."""
    module_name, class_name = builder.split(":")
    tree = ast.parse((Path(__file__).parent / f"{module_name}.py").read_text())
    constants: dict[str, ast.expr] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign):
            constants.update({t.id: node.value for t in node.targets if isinstance(t, ast.Name)})
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and node.value:
            constants[node.target.id] = node.value
    init = next(item for node in tree.body
                if isinstance(node, ast.ClassDef) and node.name == class_name
                for item in node.body
                if isinstance(item, ast.FunctionDef) and item.name == "__init__")
    args = init.args
    positional = args.posonlyargs + args.args
    defaults: list[ast.expr | None] = [None] * (len(positional) - len(args.defaults))
    pairs = [*zip(positional, [*defaults, *args.defaults], strict=True),
             *zip(args.kwonlyargs, args.kw_defaults, strict=True)]

    def value(node: ast.expr | None) -> Any:
        if node is None:
            return REQUIRED
        if isinstance(node, ast.Name) and node.id in constants:
            node = constants[node.id]
        try:
            return ast.literal_eval(node)
        except ValueError:
            return ast.unparse(node)

    return {arg.arg: value(default) for arg, default in pairs if arg.arg != "self"}


def _cheetah(name: str, variant: str, change: str, schedule: str) -> TaskEntry:
    return TaskEntry(name, "cheetah:HalfCheetahTask", change, schedule, False,
                     "gymnasium[mujoco]", {"variant": variant})


def _minitaur(name: str, variant: str, change: str, schedule: str) -> TaskEntry:
    return TaskEntry(name, "minitaur:MinitaurTask", change, schedule, False, "pybullet",
                     {"variant": variant})


TASKS: dict[str, TaskEntry] = {
    entry.name: entry
    for entry in (
        TaskEntry("sawyer_peg", "sawyer:SawyerPegTask", "goal (box) position (R)",
                  "per episode, one of 4 bands around the start (C.2, mapped; see "
                  "envs/sawyer.py); r = 1(|peg - goal| <= 0.05) - |peg - goal|", True,
                  "metaworld"),
        TaskEntry("sawyer_reach", "sawyer:SawyerReachTask", "goal position (R)",
                  "s^g_i = centre + [0.1|cos(0.2i)|, 0.1 sin(0.5i), 0.2]; r = -|hand - goal|",
                  False, "metaworld"),
        _cheetah("half_cheetah_wind_cont", "wind_cont", "wind force (D), continuous",
                 "f_w = 10 + 10 sin(0.005 t)"),
        _cheetah("half_cheetah_wind_aep", "wind_aep", "wind force (D), across episodes",
                 "f_w = 10 + 10 sin(0.5 i)"),
        _cheetah("half_cheetah_wind_aep_damping", "wind_aep_damping",
                 "wind force (D), across episodes", "f_w = 10 + 3 * 1.01^(-ceil(i/10)) sin(0.5 i)"),
        _cheetah("half_cheetah_wind_aep_linear", "wind_aep_linear",
                 "wind force (D), across episodes", "f_w = 5 + 0.02 |i - 1500|"),
        _cheetah("half_cheetah_wind_wep", "wind_wep", "wind force (D), within episodes",
                 "f_w = 10 + 10 sin(0.4 floor(t/10))"),
        _cheetah("half_cheetah_joint_aep", "joint_aep", "disabled joint (A), across episodes",
                 "one actuator chosen uniformly at each episode is zeroed"),
        _cheetah("half_cheetah_speed_aep", "speed_aep", "target speed (R), across episodes",
                 "v_g = 1.5 + 1.5 sin(0.2 i)"),
        _cheetah("half_cheetah_wind_speed_aep", "wind_speed_aep",
                 "wind force (D) + target speed (R), across episodes",
                 "f_w = 10 + 10 sin(w i), v_g = 1.5 + 1.5 sin(w i), w = degree (0.5)"),
        _minitaur("minitaur_mass_cont", "mass_cont", "mass (D), continuous",
                  "m_t = 1.0 + 0.75 sin(0.005 t)"),
        _minitaur("minitaur_mass_wep", "mass_wep", "mass (D), within episodes",
                  "m_t = 1.0 + 0.75 sin(0.3 floor(t/20))"),
        _minitaur("minitaur_mass_speed_aep", "mass_speed_aep",
                  "mass (D) + target speed (R), across episodes",
                  "m_i = 1.0 + 0.5 sin(0.5 i), s_v = 0.3 + 0.2 sin(0.5 i)"),
        _minitaur("minitaur_speed_aep", "speed_aep", "target speed (R), across episodes",
                  "s_v = 0.3 + 0.2 sin(0.5 i) (the R+D row's schedule), mass fixed"),
        TaskEntry("robosuite_lift_mass", "robosuite_tasks:RobosuiteLiftTask",
                  "cube mass (D), across episodes",
                  "m_i = m_0 (1 + 0.5 sin(0.5 i)), m_0 = 0.0702 kg; robosuite's shaped reward",
                  False, "robosuite"),
        TaskEntry("synthetic_fnmdp", "synthetic:SyntheticFNMDP",
                  "θ^s (D) and θ^r (R), across episodes, known graph",
                  "θ^s_i = sin(0.5 i), θ^r_i = cos(0.3 i); r tracks a θ^r-dependent target",
                  False, "pixel_fans"),
        TaskEntry("generated_fnmdp", "generated:GeneratedFNMDP",
                  "θ^s (D) and θ^r (R), a random process per process_seed, known graph",
                  "across episodes, within episodes or continuous (change=); see "
                  "envs/generated.py", False, "pixel_fans"),
    )
}


def task_names() -> list[str]:
    """Every registered task, in table order."""
    return list(TASKS)


def get_task(name: str) -> TaskEntry:
    """The table row of `name`, or `UnknownTask` naming the closest known tasks."""
    if name in TASKS:
        return TASKS[name]
    close = difflib.get_close_matches(name, TASKS, n=3, cutoff=0.4)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise UnknownTask(
        f"unknown task {name!r}{hint} (`python -m pixel_fans.envs` lists them; "
        f"or use {GYM_PREFIX}ID for a gymnasium env)"
    )


def parse_task_options(task: str, text: str | None) -> dict[str, Any]:
    """`--task-options` text, `KEY=VALUE[,KEY=VALUE...]`, as constructor arguments of `task`.

    Values are read as JSON where they parse (numbers, true/false), else kept as strings. A
    registered task takes only the options its row names; a gym:ID passes any to `gym.make`.
    """
    if not text:
        return {}
    options: dict[str, Any] = {}
    for item in text.split(","):
        key, equals, value = (part.strip() for part in item.partition("="))
        if not equals or not key:
            raise ValueError(f"--task-options {text!r}: {item!r} is not KEY=VALUE")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            options[key] = value
    own = inspect.signature(make_env).parameters  # what make_env sets from the run's flags
    flags = sorted(key for key in options if key in own and own[key].kind is own[key].KEYWORD_ONLY)
    if flags:
        raise ValueError(f"--task-options: {', '.join(flags)} is set by the run's own flags "
                         "(--pixels, --image-size, --frame-stack, --camera, --seed), not a task "
                         "option")
    if not task.startswith(GYM_PREFIX):
        entry = get_task(task)
        unknown = sorted(set(options) - set(entry.options))
        if unknown:
            raise ValueError(f"--task-options: {task} has no option {', '.join(unknown)} "
                             f"(its options: {', '.join(entry.options)})")
        options = _typed_options(entry, options)
    return options


def _typed_options(entry: TaskEntry, options: dict[str, Any]) -> dict[str, Any]:
    """`options` checked against the types of the builder's defaults (an int where a float
    goes becomes a float); a `ValueError` for a wrong type or a non-finite number."""
    parameters = inspect.signature(_import_builder(entry)).parameters
    typed: dict[str, Any] = {}
    for key, value in options.items():
        default = parameters[key].default if key in parameters else None
        kind = type(default) if default not in (None, inspect.Parameter.empty) else None
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if kind is float and number:
            value = float(value)
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"--task-options {key}={value}: not a finite number")
        if (kind is not None and not isinstance(value, kind)) or (
                kind is int and isinstance(value, bool)):
            wanted = {int: "an integer", float: "a number", bool: "true or false",
                      str: "a string"}.get(kind, kind.__name__ if kind else "")
            raise ValueError(f"--task-options {key}={value}: {entry.name}'s {key} takes "
                             f"{wanted} (default {default})")
        typed[key] = value
    return typed


def _import_builder(entry: TaskEntry) -> type:
    module_name, class_name = entry.builder.split(":")
    try:
        module = importlib.import_module(f"pixel_fans.envs.{module_name}")
    except ModuleNotFoundError as error:
        if error.name and error.name.startswith("pixel_fans"):
            raise
        raise MissingSuite(
            f"task {entry.name!r} needs {entry.requires} ({error}); "
            f"install it with `bash scripts/setup.sh` or `pip install {entry.requires}`"
        ) from error
    builder: type = getattr(module, class_name)
    return builder


def env_factory(task: str, **kwargs: Any) -> Callable[[], gym.Env]:
    """A picklable no-argument builder of `make_env(task, **kwargs)`'s env (for vector envs)."""
    return functools.partial(_build_env_only, task, **kwargs)


def _build_env_only(task: str, **kwargs: Any) -> gym.Env:
    return make_env(task, **kwargs)[0]


def make_env(
    task: str,
    *,
    pixels: bool = False,
    image_size: int = 64,
    frame_stack: int = 4,
    camera: str | None = None,
    seed: int | None = None,
    fast_render: bool = True,
    **task_kwargs: Any,
) -> tuple[gym.Env, EnvSpec]:
    """Build `task` and return it with its `EnvSpec`.

    pixels: observations are uint8 `(frame_stack, image_size, image_size, 3)`, newest frame last;
        otherwise the symbolic state. camera: the task's camera name (None: its default).
    seed: used by the env's first `reset()` when that gets no seed of its own.
    fast_render: no shadows, reflections or multisampling (False: the model's own look).
    task_kwargs: task options, e.g. `degree=0.3` for `half_cheetah_wind_speed_aep`.
    """
    if task.startswith(GYM_PREFIX):
        from pixel_fans.envs.gym_task import make_gym_task

        return make_gym_task(task, seed=seed, pixels=pixels, image_size=image_size,
                             frame_stack=frame_stack, **task_kwargs)
    entry = get_task(task)
    if image_size < 1 or frame_stack < 1:
        raise ValueError(
            f"image_size and frame_stack must be >= 1, got {image_size} and {frame_stack}"
        )
    builder = _import_builder(entry)
    env = builder(
        pixels=pixels,
        image_size=image_size,
        frame_stack=frame_stack,
        camera=camera,
        fast_render=fast_render,
        **{**entry.kwargs, **task_kwargs},
    )
    env.initial_seed = seed
    return env, env.make_spec(task)
