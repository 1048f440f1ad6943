"""The command line of `python -m pixel_fans.train`: every `TrainConfig` value a flag named by its
path (`--model.k-kl`, `--run.total-steps`), its docstring the `--help` text, its default the
chosen preset's.

Field docstrings (the string literal under a field, as CleanRL's `Args` has them) are read from
the classes' source with `ast`, so the help and the code cannot drift apart. The flat config's
flags stay as aliases (`--total-steps`, `--sac-batch`, the `--no-masks` switches). Booleans get
`--section.name` and `--section.no-name`. `--config FILE` starts from a saved config.json
instead of a preset. Errors are one line (argparse prints the whole usage first).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import json
import sys
import textwrap
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import torch

from pixel_fans.run.config import (
    BUNDLES,
    FLAT_NAMES,
    PRESETS,
    SWITCHES,
    EnvConfig,
    TrainConfig,
    get_path,
    is_optional,
    leaf_fields,
    preset_config,
    with_values,
)

USAGE_ERROR = 2
PROG = "python -m pixel_fans.train"
NOT_FROM_FILE = ("run.run_dir", "run.resume")
"""Paths a `--config` file does not carry over: the new run gets its own folder."""


def field_docs(cls: type) -> dict[str, str]:
    """`{field: docstring}` of a dataclass, from its source."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        body = tree.body[0].body  # type: ignore[attr-defined]
        for node, following in itertools.pairwise(body):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(following, ast.Expr)
                    and isinstance(following.value, ast.Constant)
                    and isinstance(following.value.value, str)):
                docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def _option(path: str) -> str:
    return "--" + path.replace("_", "-")


def negated_flag(path: str) -> str:
    """`--model.no-learn-masks` for `model.learn_masks`, `--no-pixels` for `pixels`."""
    head, _, name = path.rpartition(".")
    return _option(f"{head}.no_{name}" if head else f"no_{name}")


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_ERROR, f"pixel_fans.train: error: {message} (see --help)\n")


def default_preset() -> str:
    """`paper` with CUDA, `cpu` without."""
    return "paper" if torch.cuda.is_available() else "cpu"


def build_parser(defaults: TrainConfig) -> argparse.ArgumentParser:
    """Every path of `TrainConfig` a flag (its flat alias beside it), grouped by section, with
    `defaults`' values in the help. No flag has a parser default: the namespace holds only what
    the command line gives."""
    parser = OneLineParser(
        prog=PROG, argument_default=argparse.SUPPRESS,
        usage=f"{PROG} [--preset P | --config FILE] [--task TASK] [--pixels | --symbolic] "
              "[--method M] [options]",
        description="Train FANS-RL (or the SAC / Oracle baselines) on a non-stationary task.",
        epilog=f"presets: {', '.join(PRESETS)}; `python -m pixel_fans.envs` lists the tasks.",
    )
    parser.add_argument("--config", metavar="FILE",
                        help="start from a saved config.json (a run's RUN_DIR/config.json) "
                             "instead of a preset; flags given beside it win; its run dir is "
                             "not carried over")
    aliases = {path: name for name, path in FLAT_NAMES.items()}
    groups: dict[str, argparse._ArgumentGroup] = {}
    docs: dict[type, dict[str, str]] = {TrainConfig: field_docs(TrainConfig)}
    for path, (owner, item, annotation) in leaf_fields().items():
        section = path.partition(".")[0] if "." in path else "general"
        if section not in groups:
            groups[section] = parser.add_argument_group(section, docs[TrainConfig].get(section))
        group = groups[section]
        help_text = docs.setdefault(owner, field_docs(owner)).get(item.name, "")
        help_text = f"{help_text} (default: {get_path(defaults, path)})".replace("%", "%%")
        names = [_option(path)] + ([_option(aliases[path])] if path in aliases else [])
        kind = typing.get_args(annotation)[0] if is_optional(annotation) else annotation
        if kind is bool:
            negatives = [negated_flag(path)] + (
                [negated_flag(aliases[path])] if path in aliases else [])
            group.add_argument(*names, dest=path, action="store_const", const=True,
                               help=f"{help_text} [off: {', '.join(negatives)}]")
            group.add_argument(*negatives, dest=path, action="store_const", const=False,
                               help=argparse.SUPPRESS)
            continue
        if typing.get_origin(kind) is typing.Literal:
            group.add_argument(*names, dest=path, choices=typing.get_args(kind), help=help_text)
        elif typing.get_origin(kind) is tuple:
            group.add_argument(*names, dest=path, type=typing.get_args(kind)[0], nargs="+",
                               metavar=item.name.upper(), help=help_text)
        else:
            group.add_argument(*names, dest=path, type=kind, metavar=item.name.upper(),
                               help=help_text)
    switches = parser.add_argument_group("switches", "ablations and outputs, one flag each")
    for name, (path, value) in SWITCHES.items():
        switches.add_argument(_option(name), dest=path, action="store_const", const=value,
                              help=f"set {_option(path)[2:]} to {value}")
    for name, paths in BUNDLES.items():
        shown = " ".join(f"{_option(path)[2:]}={value}" for path, value in paths.items())
        switches.add_argument(_option(name), dest=name, action="store_const", const=True,
                              help=f"set {shown} (flags given beside it win)")
    switches.add_argument("--symbolic", dest="env.pixels", action="store_const", const=False,
                          help="observe the symbolic state (the same as --no-pixels)")
    return parser


def _base_config(argv: Sequence[str]) -> TrainConfig:
    """The preset's config with the task's defaults, or the `--config` file's (without its run
    dir)."""
    first = OneLineParser(prog=PROG, add_help=False)
    first.add_argument("--preset", choices=list(PRESETS))
    first.add_argument("--config", type=Path)
    first.add_argument("--task", "--env.task", dest="task", default=EnvConfig.task)
    known = first.parse_known_args(argv)[0]
    if known.config is None:
        return preset_config(known.preset or default_preset(), known.task)
    if known.preset is not None:
        first.error("--preset and --config both give the defaults; drop one of them")
    try:
        saved = TrainConfig.from_json(known.config.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, TypeError, ValueError) as error:
        first.error(f"--config {known.config}: {error}; give a run's config.json")
    return with_values(saved, dict.fromkeys(NOT_FROM_FILE))


def given_values(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """`{path: value}` of what the command line sets itself (not from a default), with
    `config` for a `--config` file."""
    argv = list(sys.argv[1:] if argv is None else argv)
    return _given(argv, _base_config(argv))


def _given(argv: Sequence[str], base: TrainConfig) -> dict[str, Any]:
    """`given_values` with the defaults (for --help) of `base`."""
    values = vars(build_parser(base).parse_args(argv))
    return {path: tuple(value) if isinstance(value, list) else value  # nargs="+" fields
            for path, value in values.items()}


def parse_config(argv: Sequence[str] | None = None) -> TrainConfig:
    """The `TrainConfig` of a command line: its flags over the preset's (or `--config` file's)
    values over the dataclass defaults."""
    argv = list(sys.argv[1:] if argv is None else argv)
    base = _base_config(argv)  # read once: a --config file is not read twice
    values = _given(argv, base)
    values.pop("config", None)
    try:
        return with_values(base, values)
    except (TypeError, ValueError) as error:  # a model value its own checks refuse
        OneLineParser(prog=PROG).error(str(error))


def given_fields(argv: Sequence[str] | None = None) -> set[str]:
    """The config paths that the command line sets itself (and `config` for `--config`)."""
    return set(given_values(argv))
