"""`python -m pixel_fans.train`: parse the flags, check them, and call `run()`.

Everything that trains lives in `pixel_fans.run`; this file only turns a command line into a
`TrainConfig` (`run/cli.py`: flags over the preset's defaults over the dataclass defaults), hands
the loop its Rerun sink (`viz`), and turns the errors a user can act on into one line on stderr
(docs/troubleshooting.md lists them). Exit status: 0 done; 2 bad input or setup (flags, task, GL
backend, run dir, resume target, a refused checkpoint) or a run folder that stops taking writes
(a full disk); 3 training stopped on non-finite updates; 130 / 143 SIGINT / SIGTERM (a
checkpoint written once training started); 1 and a traceback only for a bug.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from pixel_fans.run.interrupts import StoppedAtOnce, stop_at_once

if TYPE_CHECKING:
    from pixel_fans.run.config import TrainConfig

DIVERGED = 3


def run(config: TrainConfig, **options: Any) -> dict[str, float]:
    """`pixel_fans.run.loop.run` with the Rerun recording as its sink: what the command line
    trains (the options are `run.loop.run`'s)."""
    from pixel_fans.run.loop import run as run_loop
    from pixel_fans.viz.model_views import rerun_sink

    return run_loop(config, sink_factory=rerun_sink, **options)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        with stop_at_once("pixel_fans.train"):  # before training, torch's import included
            return _main(argv)
    except StoppedAtOnce as interrupt:
        return _fail(str(interrupt), interrupt.exit_code)


def _main(argv: Sequence[str] | None) -> int:
    from pixel_fans.run.cli import USAGE_ERROR, given_fields, parse_config
    from pixel_fans.run.config import flag

    config = parse_config(argv)
    from pixel_fans.run.setup import RESUME_OVERRIDES

    overrides: set[str] = set()
    if config.run.resume:
        given = given_fields(argv) - {"run.resume", "preset"}
        overrides = given & set(RESUME_OVERRIDES)
        if given - overrides:
            flags = ", ".join(sorted(flag(path) for path in given - overrides))
            allowed = ", ".join(flag(path) for path in RESUME_OVERRIDES)
            return _fail(f"error: {flags}: a resumed run keeps its saved config (only {allowed} "
                         "may be given with --resume); start a new run to change it",
                         USAGE_ERROR)
    from pixel_fans.envs.rendering import RenderingUnavailable, check_gl_environment

    try:  # before MuJoCo's import, which refuses these with a traceback
        check_gl_environment()
    except RenderingUnavailable as error:
        return _fail(f"error: {error}", USAGE_ERROR)
    from pixel_fans.run.checkpoint import NoCheckpoint, UnsafeCheckpoint
    from pixel_fans.run.interrupts import RunInterrupted
    from pixel_fans.run.loop import TrainingDiverged
    from pixel_fans.run.setup import UsageError

    try:
        command = ["python", "-m", "pixel_fans.train",
                   *(sys.argv[1:] if argv is None else argv)]
        run(config, resume_overrides=overrides, command=command)
    except (UsageError, RenderingUnavailable, NoCheckpoint, UnsafeCheckpoint) as error:
        return _fail(f"error: {error}", USAGE_ERROR)
    except TrainingDiverged as error:
        return _fail(f"error: {error}", DIVERGED)
    except RunInterrupted as interrupt:
        return _fail(str(interrupt), interrupt.exit_code)
    return 0


def _fail(message: str, code: int) -> int:
    print(f"pixel_fans.train: {message}", file=sys.stderr, flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
