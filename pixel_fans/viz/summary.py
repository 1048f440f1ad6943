"""What a .rrd file holds, read without a viewer or display: entities, row counts, time ranges.

Read with rerun-sdk's own reader (`rerun.chunk.RrdReader`), so a file it summarises is a file the
viewer opens. Used by `python -m pixel_fans.viz RUN --summary` and by the tests that check a
recording holds each entity with the expected rows on the expected timelines.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
from rerun.chunk import RrdReader

_CONTROL_COLUMNS = {"rerun.controls.RowId"}


@dataclass
class EntitySummary:
    """One entity: temporal rows, static rows, archetypes, and the range on each timeline."""

    path: str
    rows: int = 0
    static_rows: int = 0
    archetypes: set[str] = field(default_factory=set)
    ranges: dict[str, tuple[int, int]] = field(default_factory=dict)
    timeline_rows: dict[str, int] = field(default_factory=dict)

    def add_range(self, timeline: str, low: int, high: int, rows: int) -> None:
        old = self.ranges.get(timeline)
        self.ranges[timeline] = (low, high) if old is None else (min(old[0], low),
                                                                 max(old[1], high))
        self.timeline_rows[timeline] = self.timeline_rows.get(timeline, 0) + rows


@dataclass
class RecordingSummary:
    """A whole .rrd: its recording id, whether it carries a blueprint, and its entities."""

    path: Path
    application_id: str
    recording_id: str
    blueprints: int
    entities: dict[str, EntitySummary]
    timeline_kinds: dict[str, str]
    """`sequence` or `timestamp` per timeline name."""

    def entity(self, path: str) -> EntitySummary:
        """The entity at `path` (with or without the leading `/`); KeyError listing the known."""
        key = path if path.startswith("/") else f"/{path}"
        if key not in self.entities:
            raise KeyError(f"{path!r} is not in {self.path}; it holds {sorted(self.entities)}")
        return self.entities[key]


def summarize(path: Path) -> RecordingSummary:
    """Summarise the first recording of the .rrd file at `path` (ValueError: none, unreadable)."""
    try:
        reader = RrdReader(path)
        recordings = reader.recordings()
    except RuntimeError as error:  # rerun's reader: not an RRD file, truncated, unreadable
        raise ValueError(str(error)) from error
    if not recordings:
        raise ValueError(f"{path} holds no recording")
    store = recordings[0]
    entities: dict[str, EntitySummary] = {}
    kinds: dict[str, str] = {}
    for chunk in reader.stream(store=store):
        entry = entities.setdefault(chunk.entity_path, EntitySummary(chunk.entity_path))
        batch = chunk.to_record_batch()
        timelines = set(chunk.timeline_names)
        for name in batch.schema.names:
            if name not in _CONTROL_COLUMNS and name not in timelines:
                entry.archetypes.add(name.split(":")[0])
        if chunk.is_static:
            entry.static_rows += chunk.num_rows
            continue
        entry.rows += chunk.num_rows
        for timeline in chunk.timeline_names:
            column = batch.column(timeline)
            kinds[timeline] = "timestamp" if pa.types.is_timestamp(column.type) else "sequence"
            values = column.cast(pa.int64()) if pa.types.is_timestamp(column.type) else column
            bounds = pc.min_max(values)
            entry.add_range(timeline, bounds["min"].as_py(), bounds["max"].as_py(),
                             chunk.num_rows - column.null_count)
    return RecordingSummary(Path(path), store.application_id, store.recording_id,
                            len(reader.blueprints()), dict(sorted(entities.items())), kinds)


def _format_range(kind: str, low: int, high: int) -> str:
    if kind != "timestamp":
        return f"{low}..{high}"
    start = dt.datetime.fromtimestamp(low / 1e9, tz=dt.timezone.utc)
    return f"{start:%Y-%m-%d %H:%M:%S} UTC +{(high - low) / 1e9:.1f} s"


def format_summary(summary: RecordingSummary) -> str:
    """A plain-text table: one line per entity with rows, archetypes and per-timeline ranges."""
    lines = [
        f"{summary.path}: application {summary.application_id}, recording "
        f"{summary.recording_id}, {len(summary.entities)} entities, "
        f"{'a blueprint' if summary.blueprints else 'no blueprint'}",
    ]
    width = max((len(path) for path in summary.entities), default=10)
    timelines = sorted(summary.timeline_kinds, key=lambda t: (t == "log_time", t))
    for path, entity in summary.entities.items():
        if path.startswith("/__"):
            continue
        archetypes = ",".join(sorted(entity.archetypes))
        parts = [f"{path:<{width}}", f"rows {entity.rows:>6}"]
        if entity.static_rows:
            parts.append(f"static {entity.static_rows}")
        parts += [f"{name} {_format_range(summary.timeline_kinds[name], *entity.ranges[name])}"
                  for name in timelines if name in entity.ranges]
        parts.append(f"[{archetypes}]")
        lines.append("  ".join(parts))
    return "\n".join(lines)
