"""`python -m pixel_fans.sweep`: train every (task, method, seed, grid point) on Ray.

    python -m pixel_fans.sweep --tasks half_cheetah_wind_aep,sawyer_reach \\
        --methods fans,sac,oracle --seeds 5 --preset cpu --out results/table_a1 \\
        [--grid model.k-kl=0.05,0.5] [--address ADDR] [--cpus-per-run C] [--gpus-per-run G] \\
        [-- extra train flags]

Each run is a `python -m pixel_fans.train` process over its own run folder (under --runs,
default runs/sweeps/<name of out>), scheduled on a local Ray (this machine's cores) or on the
cluster at --address. A finished run leaves its results (config.json, metrics.jsonl, graph.json,
theta_trace.csv: kilobytes) in <out>/<run>/, to commit. Repeating the command starts nothing
whose result is there and resumes an interrupted run from its checkpoint. `python -m
pixel_fans.report <out>` reads the results. Exit status: 0 every run finished; 2 bad input; 3
some runs failed (each is named with its log; rerun to retry them); 130 / 143 on Ctrl-C /
SIGTERM (the running runs checkpoint; rerun to resume).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from typing import NoReturn

from pixel_fans.run.config import PRESETS
from pixel_fans.sweep.plan import METHODS, SweepConfig, SweepError

PROG = "python -m pixel_fans.sweep"
USAGE_ERROR, RUNS_FAILED = 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_ERROR, f"pixel_fans.sweep: error: {message} (see --help)\n")


def _names(text: str) -> tuple[str, ...]:
    return tuple(name for name in text.split(",") if name)


def _grid(text: str) -> tuple[str, tuple[str, ...]]:
    key, sep, values = text.partition("=")
    if not sep or not key or not _names(values):
        raise argparse.ArgumentTypeError(f"{text!r}: give KEY=V1,V2 (e.g. model.k-kl=0.05,0.5)")
    return key, _names(values)


def parse_sweep(argv: Sequence[str]) -> SweepConfig:
    """The `SweepConfig` of a command line (train flags after `--`)."""
    argv = list(argv)
    extra: list[str] = []
    if "--" in argv:
        cut = argv.index("--")
        argv, extra = argv[:cut], argv[cut + 1:]
    fields = {f.name: f for f in SweepConfig.__dataclass_fields__.values()}
    parser = _Parser(prog=PROG, description=(__doc__ or "").split("\n\n")[0],
                     epilog="Train flags after `--` go to every run (python -m pixel_fans.train "
                            "--help lists them). See docs/sweeps.md.")
    parser.add_argument("--tasks", type=_names, required=True, help="comma-separated tasks")
    parser.add_argument("--methods", type=_names, default=METHODS,
                        help=f"comma-separated, of {','.join(METHODS)} (default all)")
    parser.add_argument("--seeds", type=int, default=fields["seeds"].default,
                        help="seeds per task, method and grid point (default %(default)s)")
    parser.add_argument("--preset", default=fields["preset"].default, choices=list(PRESETS),
                        help="preset of every run (default %(default)s)")
    parser.add_argument("--out", required=True, help="result folder, e.g. results/table_a1")
    parser.add_argument("--runs", help="run folders (default runs/sweeps/<name of out>)")
    parser.add_argument("--grid", type=_grid, action="append", default=[], metavar="KEY=V1,V2",
                        help="a train setting to vary (repeat for a product)")
    parser.add_argument("--address", help="join this Ray cluster instead of a local Ray")
    parser.add_argument("--cpus-per-run", type=float, default=fields["cpus_per_run"].default,
                        help="Ray CPUs per run (default %(default)s)")
    parser.add_argument("--gpus-per-run", type=float, default=fields["gpus_per_run"].default,
                        help="Ray GPUs per run, fractions pack runs on a GPU (default 0)")
    args = parser.parse_args(argv)
    return SweepConfig(tasks=args.tasks, out=args.out, methods=args.methods, seeds=args.seeds,
                       preset=args.preset, runs=args.runs, grid=tuple(args.grid),
                       address=args.address, cpus_per_run=args.cpus_per_run,
                       gpus_per_run=args.gpus_per_run, extra=tuple(extra))


def main(argv: Sequence[str] | None = None) -> int:
    from pixel_fans.sweep.schedule import SweepInterrupted, run_sweep

    try:
        outcome = run_sweep(parse_sweep(sys.argv[1:] if argv is None else argv))
    except SweepError as error:
        print(f"pixel_fans.sweep: error: {error}", file=sys.stderr, flush=True)
        return USAGE_ERROR
    except SweepInterrupted as interrupt:
        print(f"pixel_fans.sweep: {interrupt}: the running runs wrote checkpoints; rerun the "
              "same command to resume them", file=sys.stderr, flush=True)
        return 128 + interrupt.signum
    except KeyboardInterrupt:  # before any run started
        print("pixel_fans.sweep: interrupted before any run started", file=sys.stderr)
        return 128 + signal.SIGINT
    if outcome.failed:
        print(f"pixel_fans.sweep: {len(outcome.failed)} of {outcome.planned} runs failed "
              f"({', '.join(sorted(outcome.failed))}); rerun the same command to retry them",
              file=sys.stderr, flush=True)
        return RUNS_FAILED
    return 0


if __name__ == "__main__":
    sys.exit(main())
