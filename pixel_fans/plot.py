"""`python -m pixel_fans.plot RUN_DIR... --out curves.png`: learning curves across runs and seeds.

Each RUN_DIR is a training run's folder, or a folder of them (such as the `--out` of
`pixel_fans.bench.learning`). The curves of `--metric` (default `eval/return`) are read from each
run's metrics.jsonl, grouped by the run's method (config.json), put on one grid of env steps (a
run's value at a step is its latest logged one, so runs logged at different steps line up; a
run adds to the grid only up to its last row), and drawn as the mean with a 95% confidence band
(Student's t over the runs at each step; no band where one run is left). The PNG is written with
matplotlib's Agg backend, so no display is needed. Bad input prints one line and exits with 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

USAGE_ERROR = 2
PROG = "python -m pixel_fans.plot"
GRID_POINTS = 200


class PlotError(ValueError):
    """Nothing to draw from what was given (the message says why)."""


@dataclass(frozen=True)
class Curve:
    """One run's values of one metric against env steps."""

    run_dir: Path
    method: str
    steps: np.ndarray
    values: np.ndarray


def run_dirs(paths: Sequence[Path]) -> list[Path]:
    """The run folders among `paths` and their direct subfolders (those with config.json)."""
    found: list[Path] = []
    for path in paths:
        if (path / "config.json").is_file():
            found.append(path)
        elif path.is_dir():
            found.extend(sorted(child for child in path.iterdir()
                                if (child / "config.json").is_file()))
        else:
            raise PlotError(f"{path}: no such folder")
    if not found:
        raise PlotError(f"no run folders (with config.json) in {', '.join(map(str, paths))}")
    return found


def read_curve(run_dir: Path, metric: str) -> Curve | None:
    """`metric` over the run's metrics.jsonl rows (None where it never logged it)."""
    method = str(json.loads((run_dir / "config.json").read_text()).get("method", "?"))
    steps, values = [], []
    metrics = run_dir / "metrics.jsonl"
    if not metrics.is_file():
        return None
    for line in metrics.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # a row cut short by a crash
            continue
        if isinstance(row, dict) and row.get(metric) is not None:
            steps.append(float(row["step"]))
            values.append(float(row[metric]))
    if not steps:
        return None
    order = np.argsort(steps, kind="stable")
    return Curve(run_dir, method, np.asarray(steps)[order], np.asarray(values)[order])


def band(curves: Sequence[Curve], grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, low, high) of the curves on `grid`: each run's latest value at or before a step,
    over the runs that have logged by then and not yet ended; NaN where none has."""
    from scipy import stats

    table = np.full((len(curves), len(grid)), np.nan)
    for row, curve in enumerate(curves):
        index = np.searchsorted(curve.steps, grid, side="right") - 1
        inside = (index >= 0) & (grid <= curve.steps[-1])
        table[row, inside] = curve.values[index[inside]]
    counts = np.sum(~np.isnan(table), axis=0)
    with warnings.catch_warnings():  # a grid step no run covers is NaN, not a warning
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(table, axis=0)
        sem = np.nanstd(table, axis=0, ddof=1) / np.sqrt(np.maximum(counts, 1))
    half = np.where(counts > 1, stats.t.ppf(0.975, np.maximum(counts - 1, 1)) * sem, 0.0)
    return mean, mean - half, mean + half


def plot(paths: Sequence[Path], out: Path, metric: str = "eval/return") -> dict[str, int]:
    """Draw the curves of `metric` for the runs under `paths` into `out` (a .png); returns the
    number of runs per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if out.suffix.lower() != ".png":
        raise PlotError(f"--out {out}: the figure is written as PNG; give a .png path")
    curves = [curve for run in run_dirs(paths) if (curve := read_curve(run, metric))]
    if not curves:
        raise PlotError(f"no run logged {metric!r}; see a run's metrics.jsonl for its keys")
    methods = sorted({curve.method for curve in curves})
    end = max(float(curve.steps[-1]) for curve in curves)
    start = min(float(curve.steps[0]) for curve in curves)
    grid = np.linspace(start, end, GRID_POINTS) if end > start else np.array([start])
    figure, axes = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for method in methods:
        group = [curve for curve in curves if curve.method == method]
        mean, low, high = band(group, grid)
        runs = f"{len(group)} run" + ("s" if len(group) > 1 else "")
        line, = axes.plot(grid, mean, label=f"{method} ({runs})")
        axes.fill_between(grid, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    axes.set_xlabel("env steps")
    axes.set_ylabel(metric)
    axes.legend()
    axes.grid(alpha=0.3)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    plt.close(figure)
    return {method: sum(curve.method == method for curve in curves) for method in methods}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Learning curves of runs, by method, with a 95% CI band.")
    parser.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR",
                        help="run folders, or folders of them")
    parser.add_argument("--metric", default="eval/return",
                        help="a metrics.jsonl key (default: eval/return)")
    parser.add_argument("--out", type=Path, default=Path("curves.png"),
                        help="the PNG to write (default: curves.png)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        counts = plot(args.runs, args.out, args.metric)
    except (PlotError, OSError) as error:
        print(f"pixel_fans.plot: error: {error}", file=sys.stderr, flush=True)
        return USAGE_ERROR
    shown = ", ".join(f"{method} {count}" for method, count in counts.items())
    print(f"pixel_fans.plot: {args.metric} of runs by method ({shown}) -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
