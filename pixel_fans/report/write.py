"""Writing a report folder from result folders: report.md, summary.md (its final-return table
alone, which `scripts/readme_results.py` copies into the README), final_returns.csv,
curves.png.

Everything is computed from the result files alone (`run.results`), in a fixed order and with
a seeded bootstrap, so a rerun on the same results writes the same bytes.
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections.abc import Sequence
from pathlib import Path

from pixel_fans.report.curves import NAMES, plot_curves
from pixel_fans.report.latency import Latency, trace_latencies
from pixel_fans.report.paper import TABLE_A1
from pixel_fans.report.stats import (
    BOOTSTRAP_REPS,
    FANS,
    ORACLE,
    SAC,
    Aggregate,
    TaskRow,
    iqm,
    method_label,
    methods_of,
    probability_of_improvement,
    task_rows,
    wilcoxon_greater,
)
from pixel_fans.run.results import RunResult, load_results

REPORT, SUMMARY, CSV_FILE, CURVES = "report.md", "summary.md", "final_returns.csv", "curves.png"
SIGNIFICANCE = 0.05


def _number(value: float, digits: int = 1) -> str:
    return "–" if math.isnan(value) else f"{value:.{digits}f}"


def _mean_std(row: TaskRow, method: str) -> str:
    if method not in row.returns:
        return "–"
    spread = row.std(method)
    return f"{row.mean(method):.1f} ± {_number(spread)}" if not math.isnan(spread) else (
        f"{row.mean(method):.1f}")


def _p(value: float) -> str:
    return "–" if math.isnan(value) else f"{value:.3f}" + (" •" if value < SIGNIFICANCE else "")


def _interval(estimate: Aggregate | None) -> str:
    if estimate is None:
        return "–"
    return f"{estimate.value:.2f} [{estimate.low:.2f}, {estimate.high:.2f}]"


def final_table(rows: list[TaskRow], methods: list[str]) -> list[str]:
    """Table A1's layout: mean ± std over seeds per method, the normalised score, the one-sided
    Wilcoxon p of FANS-RL against each other method (• below 5%), the paper's values."""
    others = [label for label in methods if label != FANS]
    header = ["task", "steps", "seeds", *(NAMES.get(m, m) for m in methods),
              "normalised FANS-RL", *(f"p vs {NAMES.get(m, m)}" for m in others),
              "paper Oracle / SAC / FANS-RL", "CPU h"]
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        seeds = sorted({len(seeds) for seeds in row.returns.values()})
        paper = TABLE_A1.get(row.task)
        paper_cell = "–" if paper is None or row.pixels else " / ".join(
            f"{paper[1][m][0]:.1f}" for m in (ORACLE, SAC, FANS))
        cells = [row.label, "/".join(str(steps) for steps in sorted(row.steps)),
                 "/".join(str(n) for n in seeds),
                 *(_mean_std(row, m) for m in methods), _number(row.normalised(FANS), 2),
                 *(_p(wilcoxon_greater(row, FANS, m)) for m in others), paper_cell,
                 _number(row.cpu_hours, 2)]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def aggregate_lines(rows: list[TaskRow], methods: list[str]) -> list[str]:
    lines = ["| method | IQM of the normalised score [95% CI] | P(FANS-RL > method) [95% CI] |",
             "| --- | --- | --- |"]
    for label in methods:
        improvement = (None if label == FANS
                       else probability_of_improvement(rows, FANS, label))
        lines.append(f"| {NAMES.get(label, label)} | {_interval(iqm(rows, label))} | "
                     f"{'–' if label == FANS else _interval(improvement)} |")
    return lines


def _median_cell(values: list[float]) -> str:
    kept = [value for value in values if not math.isnan(value)]
    return _number(statistics.median(kept)) if kept else "–"


def latency_lines(rows: list[TaskRow]) -> list[str]:
    """FANS-RL's adaptation latency per task and factor, pooled over seeds (changes and reached
    summed, the median over seeds of each run's median)."""
    lines = ["| task | factor | change | changes | reached | steps (median) | episodes (median) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        by_factor: dict[str, list[Latency]] = {}
        for seed in sorted(row.traces.get(FANS, {})):
            for latency in trace_latencies(row.traces[FANS][seed]):
                by_factor.setdefault(latency.factor, []).append(latency)
        for factor, runs in sorted(by_factor.items()):
            episodes = [run.episodes for run in runs if run.episodes is not None]
            lines.append(
                f"| {row.label} | {factor} | {runs[0].kind.replace('_', '-')} | "
                f"{sum(run.changes for run in runs)} | {sum(run.reached for run in runs)} | "
                f"{_median_cell([run.steps for run in runs])} | "
                f"{_median_cell(episodes) if episodes else '–'} |")
    return lines


def runs_csv(results: list[RunResult]) -> str:
    """A row per run: what it was and what it scored."""
    handle = io.StringIO()
    writer = csv.writer(handle, lineterminator="\n")
    writer.writerow(["run", "task", "observation", "method", "seed", "steps", "final_return",
                     "final_success", "cpu_hours"])
    for result in results:
        success = result.final.get("final/success")
        writer.writerow([result.name, result.task, "pixels" if result.pixels else "symbolic",
                         method_label(result), result.seed, result.total_steps,
                         f"{float(result.final['final/return']):.4f}",
                         "" if success is None else f"{float(success):.4f}",
                         f"{result.cpu_hours:.4f}"])
    return handle.getvalue()


def write_report(folders: Sequence[Path], out: Path, title: str, command: str) -> Path:
    """The report of every finished run in `folders`, written into `out`; its report.md."""
    results = load_results(list(folders))
    if not results:
        raise ValueError(f"no finished runs in {', '.join(map(str, folders))}: give result "
                         "folders that `python -m pixel_fans.sweep` wrote")
    rows = task_rows(results)
    methods = methods_of(rows)
    table = final_table(rows, methods)
    out.mkdir(parents=True, exist_ok=True)
    (out / SUMMARY).write_text("\n".join(table) + "\n")
    (out / CSV_FILE).write_text(runs_csv(results))
    plot_curves(rows, methods, out / CURVES)
    commits = sorted({commit[:10] for result in results for commit in result.commits})
    text = [
        f"# {title}", "",
        f"Written by `{command}` from {len(results)} finished runs (result folders "
        f"{', '.join(f'`{folder}`' for folder in folders)}; commits "
        f"{', '.join(commits) or 'not recorded'}). "
        "Per-run values: [final_returns.csv](final_returns.csv).", "",
        "## Final return", "",
        "Mean ± std over seeds of each run's final evaluation return. Normalised: (FANS-RL − "
        "SAC) / (Oracle − SAC) of the means, where the Oracle leads SAC by more than the standard "
        "error of the difference (else –: knowing θ gave no edge that the seeds can tell at this "
        "budget, and the score has no scale). p: the one-sided Wilcoxon "
        "signed-rank test that FANS-RL beats that method, paired by seed (• below 5%, as in "
        "Table A1). The paper's values (Table A1, 10 runs, its budgets) are on its own scale: "
        "this project's episode lengths and budgets differ (docs/returns.md).", "",
        *table, "",
        "## Across tasks (rliable)", "",
        "Normalised scores pooled over the tasks that have one "
        f"(interquartile mean), and the probability that a FANS-RL run beats a run of the "
        f"method on the same task; 95% stratified-bootstrap intervals ({BOOTSTRAP_REPS:,} "
        "replications, seeded).", "",
        *aggregate_lines(rows, methods), "",
        "## Adaptation latency (FANS-RL)", "",
        "From each run's last evaluation (theta_trace.csv): steps from a change until the "
        "inferred θ (its best-matching dimension, fitted onto the factor) is within 10% of the "
        "factor's range of the new value; across episodes also in episodes; for continuous "
        "change the lag at which the inferred θ best follows the truth "
        "(`pixel_fans/report/latency.py`).", "",
        *latency_lines(rows), "",
        "## Learning curves", "",
        "Evaluation return, mean and 95% confidence band over seeds.", "",
        f"![learning curves]({CURVES})", "",
    ]
    report = out / REPORT
    report.write_text("\n".join(text))
    return report
