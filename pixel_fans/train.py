"""`python -m pixel_fans.train`: parse the flags, check them, and call `run()`.

Everything that trains lives in `pixel_fans.run.loop`; this file only turns a command line into a
`TrainConfig` (flags over the preset's defaults over the dataclass defaults) and turns the errors
a user can act on into one line on stderr (docs/troubleshooting.md lists them). Exit status:
0 done; 2 bad input or setup (flags, task, GL backend, run dir, resume target, a refused
checkpoint); 3 training stopped on non-finite updates; 130 / 143 SIGINT / SIGTERM (checkpoint
written); 1 and a traceback only for a bug.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
from collections.abc import Sequence
from typing import NoReturn

import torch

from pixel_fans.run.cli import add_dataclass_arguments, dataclass_from_namespace
from pixel_fans.run.config import PRESETS, TrainConfig, preset_defaults

USAGE_ERROR = 2
DIVERGED = 3
PROG = "python -m pixel_fans.train"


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


def main(argv: Sequence[str] | None = None) -> int:
    config = parse_config(argv)
    from pixel_fans.run.setup import RESUME_OVERRIDES

    overrides: set[str] = set()
    if config.resume:
        given = given_fields(argv) - {"resume", "preset"}
        overrides = given & set(RESUME_OVERRIDES)
        if given - overrides:
            flags = ", ".join(sorted("--" + name.replace("_", "-") for name in given - overrides))
            allowed = ", ".join("--" + name.replace("_", "-") for name in RESUME_OVERRIDES)
            return _fail(f"error: {flags}: a resumed run keeps its saved config (only {allowed} "
                         "may be given with --resume); start a new run to change it",
                         USAGE_ERROR)
    from pixel_fans.envs.rendering import RenderingUnavailable
    from pixel_fans.run.checkpoint import NoCheckpoint, UnsafeCheckpoint
    from pixel_fans.run.interrupts import EXIT_CODES, RunInterrupted
    from pixel_fans.run.loop import TrainingDiverged, run
    from pixel_fans.run.setup import UsageError

    try:
        run(config, resume_overrides=overrides)
    except (UsageError, RenderingUnavailable, NoCheckpoint, UnsafeCheckpoint) as error:
        return _fail(f"error: {error}", USAGE_ERROR)
    except TrainingDiverged as error:
        return _fail(f"error: {error}", DIVERGED)
    except RunInterrupted as interrupt:
        return _fail(str(interrupt), interrupt.exit_code)
    except KeyboardInterrupt:  # a second Ctrl-C while the first one's checkpoint was pending
        return _fail("interrupted twice: stopped at once, without a new checkpoint (the last "
                     "one written is kept)", EXIT_CODES[signal.SIGINT])
    return 0


def _fail(message: str, code: int) -> int:
    print(f"pixel_fans.train: {message}", file=sys.stderr, flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
