"""The numbers of a report: final returns per task and method, the normalised score, the
Wilcoxon signed-rank test of Table A1, and rliable's interquartile mean and probability of
improvement with stratified-bootstrap confidence intervals.

Methods are labelled by the run's `method` and, for a grid point of a sweep, the grid values in
its name (`fans model.k_kl=0.05`), so ablations stand beside the methods. Seeds pair runs: the
Wilcoxon test compares FANS-RL and a baseline on the seeds both have.
"""

from __future__ import annotations

import math
import statistics
import warnings
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from pixel_fans.report.paper import TABLE_A1
from pixel_fans.run.results import RunResult, task_slug

FANS, SAC, ORACLE = "fans", "sac", "oracle"
BOOTSTRAP_REPS = 10_000
"""Stratified-bootstrap replications (a fixed `numpy.random.RandomState(0)`: reruns agree)."""


def method_label(result: RunResult) -> str:
    """`fans`, or `fans model.k_kl=0.05` for a sweep's grid point (from the run's name)."""
    head = f"{task_slug(result.task)}-"
    grid = result.name.removeprefix(head).split(f"-s{result.seed}", 1)
    suffix = grid[1].lstrip("-").replace("-", " ") if len(grid) == 2 else ""
    return f"{result.method} {suffix}".strip()


@dataclass
class TaskRow:
    """Every finished run of one task and observation."""

    task: str
    pixels: bool
    returns: dict[str, dict[int, float]] = field(default_factory=lambda: defaultdict(dict))
    """Method label → seed → final return."""
    steps: set[int] = field(default_factory=set)
    """The runs' policy-step budgets."""
    cpu_hours: float = 0.0
    curves: dict[str, dict[int, dict[int, float]]] = field(
        default_factory=lambda: defaultdict(dict))
    """Method label → seed → `eval/return` by step."""
    traces: dict[str, dict[int, str]] = field(default_factory=lambda: defaultdict(dict))
    """Method label → seed → theta_trace.csv text."""

    @property
    def label(self) -> str:
        return f"{self.task} (pixels)" if self.pixels else self.task

    def mean(self, method: str) -> float:
        values = list(self.returns.get(method, {}).values())
        return statistics.mean(values) if values else math.nan

    def std(self, method: str) -> float:
        values = list(self.returns.get(method, {}).values())
        return statistics.stdev(values) if len(values) > 1 else math.nan

    @property
    def oracle_leads(self) -> bool:
        """Whether the Oracle's mean beats SAC's by more than the standard error of the
        difference: only then does the normalised score have a scale (a lead within the seeds'
        noise would divide by about nothing, and its sign by chance). False with fewer than
        two seeds of either, where there is no standard error."""
        oracle, sac = self.returns.get(ORACLE, {}), self.returns.get(SAC, {})
        if len(oracle) < 2 or len(sac) < 2:
            return False
        standard_error = math.sqrt(self.std(ORACLE) ** 2 / len(oracle)
                                   + self.std(SAC) ** 2 / len(sac))
        return self.mean(ORACLE) - self.mean(SAC) > standard_error

    def normalised(self, method: str) -> float:
        """(method − SAC) / (Oracle − SAC) of the means; nan where the Oracle does not lead SAC
        (`oracle_leads`)."""
        if not self.oracle_leads:
            return math.nan
        return (self.mean(method) - self.mean(SAC)) / (self.mean(ORACLE) - self.mean(SAC))


def task_rows(results: list[RunResult]) -> list[TaskRow]:
    """The results grouped by task and observation: Table A1's rows in its order, then the
    other tasks by name; symbolic before pixels."""
    rows: dict[tuple[str, bool], TaskRow] = {}
    for result in results:
        row = rows.setdefault((result.task, result.pixels), TaskRow(result.task, result.pixels))
        label = method_label(result)
        row.returns[label][result.seed] = float(result.final["final/return"])
        row.curves[label][result.seed] = result.evaluations
        if result.theta_trace is not None:
            row.traces[label][result.seed] = result.theta_trace
        row.steps.add(result.total_steps)
        row.cpu_hours += result.cpu_hours
    order = {task: index for index, task in enumerate(TABLE_A1)}
    return [rows[key] for key in sorted(rows, key=lambda key: (order.get(key[0], len(order)),
                                                                *key))]


def methods_of(rows: list[TaskRow]) -> list[str]:
    """Every method label, the Oracle, SAC and FANS-RL first."""
    labels = {label for row in rows for label in row.returns}
    first = [label for label in (ORACLE, SAC, FANS) if label in labels]
    return first + sorted(labels - set(first))


def wilcoxon_greater(row: TaskRow, method: str, baseline: str) -> float:
    """One-sided p of the Wilcoxon signed-rank test that `method` beats `baseline`, paired by
    seed (Table A1's test at 5%); nan with fewer than two pairs or no difference at all."""
    from scipy.stats import wilcoxon

    ours, theirs = row.returns.get(method, {}), row.returns.get(baseline, {})
    seeds = sorted(set(ours) & set(theirs))
    differences = [ours[seed] - theirs[seed] for seed in seeds]
    if len(differences) < 2 or not any(differences):
        return math.nan
    return float(wilcoxon(differences, alternative="greater").pvalue)


@dataclass(frozen=True)
class Aggregate:
    """An rliable estimate over tasks: the point value and its 95% CI."""

    value: float
    low: float
    high: float


def normalised_scores(rows: list[TaskRow], method: str) -> np.ndarray | None:
    """`(runs, tasks)` of each run's final return normalised by its task's SAC and Oracle
    means, over the tasks that have SAC, the Oracle and `method` and where the Oracle leads
    SAC; as many runs per task as the task with the fewest (rliable needs a full matrix); None
    where no task qualifies."""
    usable = [row for row in rows if {SAC, ORACLE, method} <= set(row.returns)
              and row.oracle_leads]
    if not usable:
        return None
    runs = min(len(row.returns[method]) for row in usable)
    columns = []
    for row in usable:
        span = row.mean(ORACLE) - row.mean(SAC)
        values = [row.returns[method][seed] for seed in sorted(row.returns[method])][:runs]
        columns.append([(value - row.mean(SAC)) / span for value in values])
    return np.array(columns, dtype=np.float64).T


def _bootstrap(score_dict: dict, aggregate: object) -> tuple[dict, dict]:
    """rliable's stratified-bootstrap estimates, seeded (its `random_state` is what arch<8 warns
    about; the numbers are the same). rliable 1.2's independent bootstrap, for two score sets
    (the probability of improvement), draws from numpy's global generator whatever
    `random_state` says, so that generator is seeded here too, and restored after."""
    from rliable import library

    global_state = np.random.get_state()
    np.random.seed(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            return library.get_interval_estimates(score_dict, aggregate, reps=BOOTSTRAP_REPS,
                                                  random_state=np.random.RandomState(0))
    finally:
        np.random.set_state(global_state)


def iqm(rows: list[TaskRow], method: str) -> Aggregate | None:
    """The interquartile mean of the normalised scores, with its stratified-bootstrap CI."""
    from rliable import metrics

    scores = normalised_scores(rows, method)
    if scores is None:
        return None
    points, intervals = _bootstrap({method: scores},
                                   lambda x: np.array([metrics.aggregate_iqm(x)]))
    return Aggregate(float(points[method][0]), float(intervals[method][0, 0]),
                     float(intervals[method][1, 0]))


def probability_of_improvement(rows: list[TaskRow], method: str, baseline: str
                               ) -> Aggregate | None:
    """P(`method` > `baseline`) over runs and tasks (rliable), with its bootstrap CI, on the
    final returns of the tasks both have (as many runs per task as both have)."""
    from rliable import metrics

    shared = [row for row in rows if {method, baseline} <= set(row.returns)]
    if not shared:
        return None
    runs = min(min(len(row.returns[method]), len(row.returns[baseline])) for row in shared)

    def matrix(label: str) -> np.ndarray:
        return np.array([[row.returns[label][seed] for seed in sorted(row.returns[label])][:runs]
                         for row in shared], dtype=np.float64).T

    key = f"{method},{baseline}"
    points, intervals = _bootstrap(
        {key: [matrix(method), matrix(baseline)]},
        lambda x, y: np.array([metrics.probability_of_improvement(x, y)]))
    return Aggregate(float(points[key][0]), float(intervals[key][0, 0]),
                     float(intervals[key][1, 0]))


def curve_band(curves: dict[int, dict[int, float]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps, mean and 95% half-width (Student t over seeds) of `eval/return` at the steps
    every seed evaluated."""
    from scipy.stats import t

    steps = sorted(set.intersection(*(set(curve) for curve in curves.values())))
    values = np.array([[curve[step] for step in steps] for curve in curves.values()])
    mean = values.mean(0)
    if len(values) < 2:
        return np.array(steps), mean, np.zeros_like(mean)
    half = t.ppf(0.975, len(values) - 1) * values.std(0, ddof=1) / math.sqrt(len(values))
    return np.array(steps), mean, half
