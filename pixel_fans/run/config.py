"""Training configuration: nested frozen dataclasses, named presets, and the config file.

A `TrainConfig` holds one section per part: `env` (the task and its observation), `model` (the
FN-VAE's own `FNVAEConfig`), `sac` (`SACConfig`), `policy` (what the policy sees) and `run`
(budgets, schedules, devices and outputs). Every value is addressed by its dotted path
(`model.k_kl`), which is also its flag (`--model.k-kl`); the flags of the flat config this one
replaced keep working as aliases (`FLAT_NAMES`, `SWITCHES`).

Presets give the defaults that depend on the budget; a value given on the command line wins over
its preset. `paper` follows the appendix (Tables A4-A6 for model initialisation, D.4 for sizes);
`cpu` is the default without CUDA, sized to finish within an hour on 2 cores (the Sawyer-Peg
pixel run took 25 min there; a symbolic run initialises its model longer, `SYMBOLIC_DEFAULTS`);
`debug` is tiny and is what the tests run. The FN-VAE's defaults are the structure recipe
(docs/structure.md); `--paper-model` (`BUNDLES`) puts back the appendix's loss weights and mask
training.

RUN_DIR/config.json holds every value of the resolved config; `TrainConfig.from_json` reads it
back, and also the flat config.json of runs saved before the sections existed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from pixel_fans.agent import AgentConfig, PolicyConfig, SACConfig
from pixel_fans.agent.fans import Method
from pixel_fans.model import FNVAEConfig
from pixel_fans.model.config import PAPER_VALUES

Device = Literal["auto", "cpu", "cuda"]
Preset = Literal["debug", "cpu", "paper"]
SECTIONS = ("env", "model", "sac", "policy", "run")


@dataclass(frozen=True)
class EnvConfig:
    """The task and how it is observed."""

    task: str = "sawyer_peg"
    """Task name (`python -m pixel_fans.envs` lists them) or gym:ID for any gymnasium Box env."""
    pixels: bool | None = None
    """Observe stacked frames (--pixels) or the symbolic state (--no-pixels / --symbolic); default:
    the task's mode in the paper (pixels for sawyer_peg)."""
    image_size: int = 64
    """Square frame size in pixels."""
    frame_stack: int = 4
    """Frames stacked in one observation (k)."""
    camera: str | None = None
    """Camera name (default: the task's own)."""
    env_module: str | None = None
    """Module imported before building a gym:ID task, so it can register the id."""
    task_options: str | None = None
    """Task constructor options, KEY=VALUE[,KEY=VALUE...]: e.g. degree=0.3 on
    half_cheetah_wind_speed_aep, wind_scale=2 on the Half-Cheetah wind tasks (`python -m
    pixel_fans.envs` lists each task's); any gym.make argument on a gym:ID."""


@dataclass(frozen=True)
class RunConfig:
    """Budgets and schedules of a run, where it runs, and what it writes."""

    total_steps: int = 20_000
    """Environment steps of policy learning (after model initialisation)."""
    init_episodes: int = 100
    """Episodes collected with a random policy to initialise the model (Tables A4-A6)."""
    init_updates: int = 2_000
    """Model updates of the initialisation (masks learned here, then fixed)."""
    start_steps: int = 1_000
    """Policy steps with random actions before SAC starts acting."""
    model_every: int = 1
    """Env steps between FN-VAE updates during policy learning (Alg. A2: every step)."""
    overlap_model_updates: bool = True
    """Run each FN-VAE update of policy learning on a second thread, beside the next
    model_every steps' acting and SAC updates, with acting on the model as of the update before
    (one period behind), so nothing depends on thread timing; False: each update ends before
    the next step, as in Alg. A2 (docs/paper_map.md, departure 26)."""
    model_bf16: bool = False
    """Compute the FN-VAE's losses under bf16 autocast (weights, gradients and Adam stay fp32):
    about 1.3x faster pixel updates on a CPU with AMX (docs/results/train_speed.md); off by
    default until its learning is measured."""
    update_process: bool = True
    """With overlap_model_updates on the CPU, run the updates in a worker process (its own
    interpreter, so its Python does not wait for acting's and SAC's) rather than a thread; the
    numbers are the same (`agent/update_worker.py`)."""
    model_lr_decay: float = 1.0
    """Factor on the FN-VAE's learning rates at each episode end of policy learning (1: constant).
    D.4's "decay rate 0.99" does not say per what; 0.99 here is per episode, Alg. A2's outer
    loop, so the model settles as the policy trains on it (docs/paper_map.md, departure 18)."""
    sequence_length: int = 10
    """Length k of the sequences the FN-VAE trains on."""
    model_burn_in: int = 0
    """Replay slots before each FN-VAE training window that the model runs over first, without
    gradient, so that its history LSTMs enter the window as acting's did (R2D2's burn-in); at
    least the episode length makes them match exactly (0: a fresh history at the window start,
    Alg. A1's window alone). Every window starts from the θ chain acting carried into it."""
    model_batch: int = 32
    """Sequences per FN-VAE batch (D.4: 256; the presets take fewer for speed on the CPU)."""
    replay_size: int = 50_000
    """Replay capacity in env steps (D.4.2)."""
    seed: int = 0
    """Seed of everything (envs, networks, sampling)."""
    device: Device = "auto"
    """auto: CUDA when there is one, else the CPU."""
    threads: int = 1
    """torch CPU threads (0: torch's default). One avoids oversubscribing the cores that the
    simulator and software renderer also use (docs/implementation.md)."""
    init_threads: int = 0
    """torch CPU threads while the FN-VAE fits the random episodes, when no simulator or renderer
    runs beside it (0: torch's default: one per core, or OMP_NUM_THREADS, which Ray sets to a
    sweep run's CPUs); policy learning goes back to `threads`."""
    run_dir: str | None = None
    """Where the run writes config, metrics, checkpoints, graph and recording (default:
    runs/TASK-METHOD-SEED)."""
    resume: str | None = None
    """Continue the run in this folder from its newest good checkpoint, with its saved config;
    only --total-steps (to train a finished run on), --device, --threads, --rerun-spawn and
    --rerun-connect may be given with it."""
    eval_every: int = 5_000
    """Env steps between evaluation phases (0: only at the end)."""
    eval_episodes: int = 5
    """Episodes per evaluation, with the deterministic policy."""
    checkpoint_every: int = 5_000
    """Env steps between checkpoints (one is also written at exit)."""
    keep_checkpoints: int = 3
    """How many of the newest checkpoints to keep."""
    log_every: int = 1_000
    """Policy steps between progress lines and metric rows of the losses."""
    rerun: bool = True
    """Write a Rerun recording (--no-rerun: none at all)."""
    rerun_save: str | None = None
    """Write the Rerun recording here (default: RUN_DIR/recording.rrd)."""
    rerun_spawn: bool = False
    """Open a Rerun viewer and stream to it (warns once and goes on where none can open)."""
    rerun_connect: str | None = None
    """Stream to a running viewer at this address (e.g. rerun+http://127.0.0.1:9876/proxy)."""
    rerun_every: int = 500
    """Policy steps between logged frames / reconstructions / predictions / θ (sparse)."""
    tensorboard: bool = False
    """Also write the metrics as TensorBoard scalars to RUN_DIR/tensorboard (needs the
    tensorboard package: pip install 'pixel_fans[tensorboard]')."""
    save_video: bool = False
    """Also save each evaluation's first episode as an MP4 in RUN_DIR/videos."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run reads; written to RUN_DIR/config.json."""

    preset: Preset = "cpu"
    """Budget and sizes: debug (tests), cpu (default without CUDA), paper (default with CUDA)."""
    method: Method = "fans"
    """fans (FANS-RL), sac (no θ, the same observation), oracle (SAC given the true θ)."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """The task and its observation."""
    model: FNVAEConfig = field(default_factory=FNVAEConfig)
    """The FN-VAE (FANS-RL's world model; on pixels also the baselines' state encoder)."""
    sac: SACConfig = field(default_factory=SACConfig)
    """SAC, the policy learner of every method."""
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """What the policy sees and what its critics train on."""
    run: RunConfig = field(default_factory=RunConfig)
    """Budgets, schedules, devices and outputs."""

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        """A saved config, sectioned or flat (saved before the sections existed); a
        `ValueError` for a run this version cannot rebuild: one whose FN-VAE sized θ by the
        task's true factors (saved before θ sizes were configuration), or one that set a
        `REMOVED` setting."""
        values = json.loads(text)
        if not isinstance(values, dict):
            raise ValueError("not a pixel_fans config (not a JSON object)")
        if not isinstance(values.get("run"), dict):
            return from_flat(values)
        for path, kept in REMOVED.items():
            section, name = path.split(".")
            saved = values.get(section)
            value = saved.get(name, kept) if isinstance(saved, dict) else kept
            if value != kept:
                raise ValueError(f"{path} = {value!r} is a setting this version removed "
                                 "(docs/paper_map.md); use the version that wrote this config")
        return _build(cls, values)


FLAT_NAMES: dict[str, str] = {
    **{f.name: f"env.{f.name}" for f in dataclasses.fields(EnvConfig)},
    **{f.name: f"run.{f.name}" for f in dataclasses.fields(RunConfig) if f.name != "rerun"},
    **{name: f"model.{name}" for name in ("latent_dim", "theta_s_dim", "theta_r_dim",
                                           "mask_gradient", "smoothness")},
    "mixed_theta": "model.mixed_theta_encoder",
    "sparsity_weight": "model.k_sparse",
    "mask_warmup_updates": "model.mask_warmup_steps",
    "sac_batch": "sac.batch_size",
    "critic_grad_clip": "sac.critic_grad_clip",
    **{f.name: f"policy.{f.name}" for f in dataclasses.fields(PolicyConfig)
       if f.name != "compact"},
}
"""The flags of the flat config, before the sections, and the path each one sets."""

BUNDLES: dict[str, dict[str, Any]] = {
    "paper_model": {f"model.{name}": value for name, value in PAPER_VALUES.items()},
}
"""Switches that set several paths at once (`--paper-model`: the appendix's loss weights and
mask training in place of the structure recipe); a path given itself wins over its bundle's."""

SWITCHES: dict[str, tuple[str, Any]] = {
    "no_masks": ("model.learn_masks", False),
    "no_sparsity": ("model.k_sparse", 0.0),
    "no_smoothness": ("model.k_smooth", 0.0),
    "no_compact": ("policy.compact", False),
    "no_rerun": ("run.rerun", False),
}
"""The ablation and output switches (`--no-masks`): each sets one path to one value."""

REMOVED: dict[str, Any] = {
    "run.refresh_theta_every": 0,
    "policy.standardize_theta": False,
    "policy.critic_theta": "acting",
}
"""Settings of earlier versions that measurably did not help and were removed
(docs/learning_check.md), with the value this version runs as: a saved config that set
another cannot be rebuilt."""


PRESETS: dict[str, dict[str, Any]] = {
    "debug": {"env.image_size": 16, "env.frame_stack": 2,
              "model": FNVAEConfig.tiny(latent_dim=8), "sac.batch_size": 32,
              "run.total_steps": 120, "run.init_episodes": 2, "run.init_updates": 3,
              "run.start_steps": 40, "run.model_every": 4, "run.sequence_length": 4,
              "run.model_batch": 4, "run.replay_size": 2_000, "run.eval_every": 60,
              "run.eval_episodes": 1, "run.checkpoint_every": 60, "run.log_every": 30,
              "run.rerun_every": 30,
              # a tiny model's update is too short to pay for its thread or worker process (a
              # debug run: 1.6 s without the thread, 2.1-3.4 s with); tests of the overlap ask
              # for it
              "run.overlap_model_updates": False},
    # Sized from the measured cost of a pixel FN-VAE update at 32 px, batch 16 × 10 (about 2 s,
    # 300 + 500 of them); timed end to end, the Sawyer-Peg pixel run took 25 min on 2 cores.
    # A symbolic run takes SYMBOLIC_DEFAULTS' initialisation instead.
    "cpu": {"env.image_size": 32, "model.theta_s_dim": 4, "model.theta_r_dim": 4,
            "run.total_steps": 5_000, "run.init_episodes": 20, "run.init_updates": 300,
            "run.start_steps": 1_000, "run.model_every": 10, "run.model_batch": 16,
            "run.eval_every": 2_500},
    "paper": {"env.image_size": 64, "run.total_steps": 200_000, "run.init_episodes": 100,
              "run.init_updates": 5_000, "run.start_steps": 5_000, "run.model_every": 1,
              "run.model_batch": 32, "run.eval_every": 10_000},
}
"""Each preset's values over the dataclass defaults, by path (a section name sets it whole)."""

SYMBOLIC_DEFAULTS: dict[str, dict[str, Any]] = {
    # The structure recipe's 100 random episodes and 1,800 updates of batch 32
    # (docs/structure.md): θ^s→s F1 1.00 on examples/factored_process.py against 0.67 with 20
    # episodes and batch 16. 1,800 updates of batch 16 took 8 min on one core of a symbolic
    # half_cheetah model (two runs side by side); a 32 px pixel model would take 1 h, so it
    # keeps the preset's 300.
    "cpu": {"run.init_updates": 1_800, "run.init_episodes": 100, "run.model_batch": 32},
}
"""Each preset's values for a symbolic run over its own, which are sized for pixels: they
follow the observation mode (`with_values`)."""
MODE_FOLLOWING = tuple(sorted({path for values in SYMBOLIC_DEFAULTS.values() for path in values}))
"""The paths whose value depends on the observation mode."""
WARMUP_SHARE = 800 / 1_800
"""The mask warm-up's share of the initialisation's updates in the structure recipe."""


TASK_DEFAULTS: dict[str, dict[str, Any]] = {
    # The shaped peg reward is about -0.1 a step until the goal is reached; SAC's entropy bonus
    # at α = 1 drowned it: the symbolic Oracle's success after 30k steps was 1.0 / 0.2 / 0.45
    # (seeds 0-2) at α = 1, and 1.0 on all three by 10.8k at α = 0.1 (docs/sawyer_peg.md).
    "sawyer_peg": {"sac.init_alpha": 0.1},
}
"""Each task's values over its preset's, by path: they follow the task (`with_values`)."""
TASK_FOLLOWING = tuple(sorted({path for values in TASK_DEFAULTS.values() for path in values}))
"""The paths some task sets."""


def preset_config(preset: str, task: str | None = None) -> TrainConfig:
    """The dataclass defaults with `preset` and the default task's `TASK_DEFAULTS` applied, then
    `task` (its own defaults following it)."""
    config = with_values(TrainConfig(preset=preset),  # type: ignore[arg-type]
                         {**PRESETS[preset], "model.mask_warmup_steps": None,
                          "model.mask_anneal_steps": None, **TASK_DEFAULTS.get(EnvConfig.task, {})})
    return config if task is None else with_values(config, {"env.task": task})


def _preset_value(preset: str, path: str, pixels: bool = True) -> Any:
    """The value `preset` gives `path` (its section's, or the dataclass default), for a run
    observing pixels or (`SYMBOLIC_DEFAULTS`) not."""
    if not pixels and path in SYMBOLIC_DEFAULTS.get(preset, {}):
        return SYMBOLIC_DEFAULTS[preset][path]
    values = PRESETS.get(preset, {})
    section, _, leaf = path.partition(".")
    if path in values:
        return values[path]
    if section in values:
        return getattr(values[section], leaf)
    return get_path(TrainConfig(), path)


def observes_pixels(env: EnvConfig) -> bool:
    """Whether `env` observes frames: its `pixels` flag, else its task's mode in the paper (a
    gym:ID, or a task this version does not know, symbolic; setup reports the unknown task)."""
    if env.pixels is not None:
        return env.pixels
    from pixel_fans.envs.registry import GYM_PREFIX, UnknownTask, get_task  # imports the suites

    if env.task.startswith(GYM_PREFIX):
        return False
    try:
        return get_task(env.task).pixels_default
    except UnknownTask:
        return False


def with_values(config: TrainConfig, values: Mapping[str, Any]) -> TrainConfig:
    """`config` with the values at `values`' paths (`run.seed`), flat names (`seed`), switches
    (`no_masks`) or bundles (`paper_model`) replaced, checked against their types.

    Where the task changes, each path of `TASK_FOLLOWING` not given itself takes the new task's
    `TASK_DEFAULTS` value, or else the preset's; where the observation mode changes, each path
    of `MODE_FOLLOWING` the preset's value for that mode. Where the initialisation changes,
    `model.mask_warmup_steps` follows it (`WARMUP_SHARE` of its updates; a warm-up of 0, the
    paper's, stays 0) and `model.mask_anneal_steps` the updates after the warm-up, each unless
    given itself; None asks for either.
    """
    paths: dict[str, Any] = {}
    bundled: dict[str, Any] = {}
    for name, value in values.items():
        if name in BUNDLES:
            bundled.update(BUNDLES[name] if value else {})
            continue
        if name in SWITCHES:
            path, value = SWITCHES[name] if value else (None, None)
            if path is None:
                continue
        else:
            path = FLAT_NAMES.get(name, name)
        paths[path] = value
    paths = {**bundled, **paths}
    task = paths.get("env.task")
    if task is not None and task != config.env.task:
        for path in TASK_FOLLOWING:
            paths.setdefault(path, TASK_DEFAULTS.get(task, {}).get(
                path, _preset_value(config.preset, path)))
    env_paths = {path: value for path, value in paths.items() if path.split(".")[0] == "env"}
    pixels = observes_pixels(_replace_paths(config, env_paths).env)
    if pixels != observes_pixels(config.env):
        for path in MODE_FOLLOWING:
            paths.setdefault(path, _preset_value(config.preset, path, pixels))
    warmup, anneal = "model.mask_warmup_steps", "model.mask_anneal_steps"
    asked = {path for path in (warmup, anneal) if path in paths and paths[path] is None}
    config = _replace_paths(config, {p: v for p, v in paths.items() if p not in asked})
    initialisation = {"run.init_updates", "model"} & set(paths)
    if warmup in asked or (warmup not in paths and initialisation
                           and config.model.mask_warmup_steps):
        paths[warmup] = round(WARMUP_SHARE * config.run.init_updates)
        config = _replace_paths(config, {warmup: paths[warmup]})
    if anneal in asked or (anneal not in paths and (initialisation or warmup in paths)):
        config = _replace_paths(config, {anneal: max(
            config.run.init_updates - config.model.mask_warmup_steps, 1)})
    return config


def _replace_paths(config: TrainConfig, paths: Mapping[str, Any]) -> TrainConfig:
    sections: dict[str, dict[str, Any]] = {}
    top: dict[str, Any] = {}
    leaves = leaf_fields()
    for path, value in paths.items():
        if path in leaves:
            value = checked_value(path, value, leaves[path][2])
        section, _, name = path.partition(".")
        if not name:
            top[section] = value
        elif section in SECTIONS:
            sections.setdefault(section, {})[name] = value
        else:
            raise KeyError(f"unknown config path {path!r}")
    for section, changed in sections.items():
        top[section] = replace(top.get(section, getattr(config, section)), **changed)
    return replace(config, **top)


def from_flat(values: Mapping[str, Any]) -> TrainConfig:
    """A config saved flat (before the sections) as this version spells it: the values it
    holds over the preset's model base and the dataclass defaults, as it was built then."""
    if "task" not in values or "method" not in values:
        raise ValueError("not a pixel_fans config (it has no task and method)")
    if "theta_s_dim" not in values and (values.get("method") == "fans"
                                        or values.get("pixels") is not False):
        raise ValueError("this run was saved before θ sizes were configuration: its FN-VAE "
                         "has one θ dimension per true factor, which this version never "
                         "reads; start a new run")
    preset = values.get("preset", "cpu")
    model = FNVAEConfig.tiny() if preset == "debug" else FNVAEConfig()
    base = TrainConfig(preset=preset, model=model.paper())  # the model of that time
    known = {key: value for key, value in values.items()
             if key in FLAT_NAMES or key in ("method",)}
    known.setdefault("input_clip", 0.0)  # saved before the clip existed: trained without
    if "mask_gradient" in known:  # one gradient for every mask then
        known["model.reward_mask_gradient"] = known["mask_gradient"]
    switches = {key: values[key] for key in SWITCHES if values.get(key)}
    return with_values(base, {**known, **switches, "model.mask_anneal_steps": None})


def _build(cls: type, values: Mapping[str, Any], prefix: str = "") -> Any:
    """`cls` from a JSON object: nested sections built likewise, each value checked against
    its field's type, keys this version does not know skipped, missing ones at their
    defaults; a model section's missing values of `PAPER_VALUES` at those (a config saved
    before the field existed was trained so), a missing `reward_mask_gradient` at its
    `mask_gradient`, a missing `k_kl_theta_s` or `k_kl_policy` at its `k_kl`."""
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    if cls is FNVAEConfig:
        kwargs.update({name: value for name, value in PAPER_VALUES.items() if name not in values})
    for item in dataclasses.fields(cls):
        if item.name not in values:
            continue
        value, kind, path = values[item.name], hints[item.name], prefix + item.name
        if dataclasses.is_dataclass(kind):
            if not isinstance(value, dict):
                raise ValueError(f"{path} is {value!r}, expected a section of values")
            kwargs[item.name] = _build(kind, value, f"{path}.")  # type: ignore[arg-type]
        else:
            kwargs[item.name] = checked_value(path, value, kind)
    if cls is FNVAEConfig:  # saved before the field existed: one value for all, then
        if "reward_mask_gradient" not in values:
            kwargs["reward_mask_gradient"] = kwargs["mask_gradient"]
        for name in ("k_kl_theta_s", "k_kl_policy"):
            if name not in values:
                kwargs[name] = kwargs["k_kl"]
    return cls(**kwargs)


def checked_value(path: str, value: Any, annotation: Any) -> Any:
    """`value` as the field at `path` holds it (an int where a float goes becomes a float, a
    list a tuple), or a `ValueError` that names the path and what it takes."""
    if is_optional(annotation):
        if value is None:
            return None
        annotation = next(arg for arg in typing.get_args(annotation) if arg is not type(None))
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        if value in typing.get_args(annotation):
            return value
        expected = "one of " + ", ".join(map(str, typing.get_args(annotation)))
    elif origin is tuple:
        inner = typing.get_args(annotation)[0]
        if isinstance(value, list | tuple) and value:
            return tuple(checked_value(path, item, inner) for item in value)
        expected = f"a list of {inner.__name__}"
    elif annotation is bool:
        if isinstance(value, bool):
            return value
        expected = "true or false"
    elif annotation is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        expected = "an integer"
    elif annotation is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        expected = "a number"
    elif annotation is str:
        if isinstance(value, str):
            return value
        expected = "a string"
    else:
        return value
    raise ValueError(f"{path} is {value!r}, expected {expected}")


def leaf_fields() -> dict[str, tuple[type, dataclasses.Field[Any], Any]]:
    """`{path: (owning class, field, annotation)}` for every value of a `TrainConfig`."""
    leaves: dict[str, tuple[type, dataclasses.Field[Any], Any]] = {}
    hints = typing.get_type_hints(TrainConfig)
    for item in dataclasses.fields(TrainConfig):
        kind = hints[item.name]
        if dataclasses.is_dataclass(kind):
            section_hints = typing.get_type_hints(kind)
            for inner in dataclasses.fields(kind):
                leaves[f"{item.name}.{inner.name}"] = (kind, inner,  # type: ignore[assignment]
                                                       section_hints[inner.name])
        else:
            leaves[item.name] = (TrainConfig, item, kind)
    return leaves


def get_path(config: TrainConfig, path: str) -> Any:
    """The value at a dotted path (`run.seed`) or flat name (`seed`)."""
    value: Any = config
    for part in FLAT_NAMES.get(path, path).split("."):
        value = getattr(value, part)
    return value


def flag(path: str) -> str:
    """The flag a user knows a path by: its flat alias where it has one (`--total-steps`),
    else its dotted name (`--model.k-kl`)."""
    flat = next((name for name, target in FLAT_NAMES.items() if target == path), None)
    return "--" + (flat or path).replace("_", "-")


def is_optional(annotation: Any) -> bool:
    return (typing.get_origin(annotation) in (typing.Union, types.UnionType)
            and type(None) in typing.get_args(annotation))


NOT_HASHED = ("run.total_steps", "run.device", "run.threads", "run.init_threads",
              "run.rerun_spawn",
              "run.rerun_connect", "env.env_module", "run.run_dir", "run.resume")
"""What a resumed run may be given (its budget, where and how it runs, the module that registers
its gym id) and the folder's path: left out of `config_hash`."""


def config_hash(config: TrainConfig) -> str:
    """A digest of everything in `config` that makes the run what it is (not `NOT_HASHED`)."""
    values = dataclasses.asdict(config)
    for path in NOT_HASHED:
        section, name = path.split(".")
        values[section][name] = None
    return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:16]


def save_config(config: TrainConfig, run_dir: Path) -> None:
    """Write the resolved config (the run's single source of truth) into the run directory."""
    (run_dir / "config.json").write_text(config.to_json() + "\n")


def agent_config(config: TrainConfig) -> AgentConfig:
    """The agent of a run: its method and the FN-VAE, SAC and policy sections."""
    return AgentConfig(method=config.method, model=config.model, sac=config.sac,
                       policy=config.policy,
                       overlap_model_updates=config.run.overlap_model_updates,
                       update_process=config.run.update_process,
                       model_bf16=config.run.model_bf16)
