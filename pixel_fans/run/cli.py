"""The command line of `python -m pixel_fans.train`: every `TrainConfig` field a flag, its
docstring the `--help` text, defaults from the chosen preset.

Field docstrings (the string literal under a field, as CleanRL's `Args` has them) are read from
the class's source with `ast`, so the help and the code cannot drift apart.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import sys
import textwrap
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn, TypeVar

import torch

from pixel_fans.run.config import PRESETS, TrainConfig, preset_defaults

USAGE_ERROR = 2
PROG = "python -m pixel_fans.train"

T = TypeVar("T")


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


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _base_type(annotation: Any) -> tuple[Any, bool]:
    """`(type, optional)` of a field annotation such as `int | None`."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
        return args[0], True
    return annotation, False


def _parse_bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type,
                            defaults: Mapping[str, Any], skip: Sequence[str] = ()) -> None:
    """One flag per field of `cls`: booleans get `--flag` / `--no-flag`, except the switches
    named `no_*` (`--no-masks`, `--no-rerun`), which get their one flag (`--no-no-masks` would
    be a double negation, and argparse's own action reads any `--no-` option as False)."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for field in dataclasses.fields(cls):
        if field.name in skip:
            continue
        kind, optional = _base_type(hints[field.name])
        help_text = f"{docs.get(field.name, '')} (default: {defaults[field.name]})"
        if kind is bool and field.name.startswith("no_"):
            parser.add_argument(_flag(field.name), dest=field.name, action="store_const",
                                const=True, default=defaults[field.name], help=help_text)
            continue
        if kind is bool:
            parser.add_argument(_flag(field.name), dest=field.name,
                                action=argparse.BooleanOptionalAction,
                                default=defaults[field.name], help=help_text)
            continue
        choices = typing.get_args(kind) if typing.get_origin(kind) is typing.Literal else None
        converter = str if choices else kind
        metavar = field.name.upper() if not choices else None
        parser.add_argument(_flag(field.name), dest=field.name, type=converter, choices=choices,
                            default=defaults[field.name], help=help_text, metavar=metavar)
        if optional:
            parser.set_defaults(**{field.name: defaults[field.name]})


def dataclass_from_namespace(cls: type[T], namespace: argparse.Namespace) -> T:
    """Build `cls` from the parsed flags that name its fields."""
    names = {field.name for field in dataclasses.fields(cls)}  # type: ignore[arg-type]
    return cls(**{key: value for key, value in vars(namespace).items() if key in names})


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line (argparse prints the whole usage first)."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_ERROR, f"pixel_fans.train: error: {message} (see --help)\n")


def default_preset() -> str:
    """`paper` with CUDA, `cpu` without."""
    return "paper" if torch.cuda.is_available() else "cpu"


def build_parser(preset: str) -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog=PROG,
        description="Train FANS-RL (or the SAC / Oracle baselines) on a non-stationary task.",
        epilog=f"presets: {', '.join(PRESETS)}; `python -m pixel_fans.envs` lists the tasks.",
    )
    add_dataclass_arguments(parser, TrainConfig, preset_defaults(preset))
    parser.add_argument("--symbolic", dest="pixels", action="store_false",
                        help="observe the symbolic state (the same as --no-pixels)")
    return parser


def parse_config(argv: Sequence[str] | None = None) -> TrainConfig:
    """The `TrainConfig` of a command line (the preset is read first: it sets the defaults)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    first = OneLineParser(prog=PROG, add_help=False)
    first.add_argument("--preset", choices=list(PRESETS), default=default_preset())
    preset = first.parse_known_args(argv)[0].preset
    namespace = build_parser(preset).parse_args(argv)
    return dataclass_from_namespace(TrainConfig, namespace)


def given_fields(argv: Sequence[str] | None = None) -> set[str]:
    """The config fields that the command line sets itself (not from a default)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    unset = object()  # argparse fills in a default only where the namespace has no value yet
    names = [field.name for field in dataclasses.fields(TrainConfig)]
    namespace = argparse.Namespace(**dict.fromkeys(names, unset))
    build_parser(default_preset()).parse_args(argv, namespace)
    return {name for name in names if getattr(namespace, name) is not unset}
