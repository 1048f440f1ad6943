"""`python -m pixel_fans.train`: parse the flags, check them, and call `run()`.

Everything that trains lives in `pixel_fans.trainer`; this file only turns a command line into a
`TrainConfig` (flags over the preset's defaults over the dataclass defaults) and reports bad input
as one line with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import torch

from pixel_fans.cli import add_dataclass_arguments, dataclass_from_namespace
from pixel_fans.config import PRESETS, TrainConfig, preset_defaults

USAGE_ERROR = 2


def default_preset() -> str:
    """`paper` with CUDA, `cpu` without."""
    return "paper" if torch.cuda.is_available() else "cpu"


def build_parser(preset: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m pixel_fans.train",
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
    first = argparse.ArgumentParser(add_help=False)
    first.add_argument("--preset", choices=list(PRESETS), default=default_preset())
    preset = first.parse_known_args(argv)[0].preset
    namespace = build_parser(preset).parse_args(argv)
    return dataclass_from_namespace(TrainConfig, namespace)


def main(argv: Sequence[str] | None = None) -> int:
    config = parse_config(argv)
    from pixel_fans.interrupts import RunInterrupted
    from pixel_fans.run_setup import UsageError
    from pixel_fans.trainer import run

    try:
        run(config)
    except UsageError as error:
        print(f"pixel_fans.train: error: {error}", file=sys.stderr)
        return USAGE_ERROR
    except RunInterrupted as interrupt:
        print(f"pixel_fans.train: {interrupt}", file=sys.stderr)
        return interrupt.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
