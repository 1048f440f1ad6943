"""The learned structure (graph.json's shape) as pictures: labelled mask heatmaps, causal graph.

graph.json holds `{"masks": {KEY: {"rows", "cols", "values", "probs"}}, "s_min", "theta_min"}`
with KEY `X->Y` (`s->s`, `a->s`, `theta_s->s`, `s->r`, `a->r`, `theta_s->theta_s`,
`theta_r->theta_r`, pixels: `s->o`). As in `envs/synthetic.py`, rows are children (the Y side) and
columns parents (the X side): `values[i][j] == 1` reads "cols[j] → rows[i]".

Rerun has no labelled-heatmap archetype (rr.Tensor shows dimension names, not row and column
names), so the heatmaps are drawn here as one RGB figure, text included, which reads the same in
the viewer, in a screenshot and on paper. The causal graph becomes rr.GraphNodes / rr.GraphEdges
with fixed positions (θ on top, states in the middle, actions below, reward and observation on the
right) so that it does not move between steps; s^min and θ^min are highlighted.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

MASK_KEYS = ("s->s", "a->s", "theta_s->s", "s->r", "a->r", "theta_s->theta_s", "theta_r->theta_r",
             "s->o")
"""Known masks, in the order they are drawn."""

COLOURS: dict[str, tuple[int, int, int]] = {
    "s": (90, 140, 200), "a": (120, 160, 110), "theta_s": (150, 110, 190),
    "theta_r": (150, 110, 190), "r": (60, 190, 90), "o": (150, 150, 150),
    "s_min": (255, 150, 30), "theta_min": (235, 60, 90),
}
"""RGB per node group; `s_min` / `theta_min` replace the group colour of highlighted nodes."""

MAX_SHOWN_STATES = 12
"""Above this many states (a pixel model's 40 latents) the graph shows s^min and its parents
only, the other states merged into one node that says how many they are."""
OTHERS = "others"

_FONT, _SCALE, _BACKGROUND, _TEXT = cv2.FONT_HERSHEY_SIMPLEX, 0.4, (24, 24, 28), (225, 225, 225)


@dataclass(frozen=True)
class Mask:
    """One mask of graph.json: `probs` and `values` float `(len(rows), len(cols))`."""

    key: str
    rows: tuple[str, ...]
    cols: tuple[str, ...]
    values: np.ndarray
    probs: np.ndarray

    @property
    def parent_group(self) -> str:
        return self.key.split("->")[0]

    @property
    def child_group(self) -> str:
        return self.key.split("->")[1]


def parse_masks(graph: Mapping[str, Any]) -> list[Mask]:
    """The non-empty masks of a graph.json dict, known keys first; ValueError when malformed."""
    masks = graph.get("masks")
    if not isinstance(masks, Mapping) or not masks:
        raise ValueError("graph needs a non-empty 'masks' mapping (graph.json shape)")
    parsed = []
    for key in sorted(masks, key=lambda k: (MASK_KEYS.index(k) if k in MASK_KEYS else 99, k)):
        if "->" not in key:
            raise ValueError(f"mask key {key!r} is not of the form 'X->Y'")
        entry = masks[key]
        rows, cols = tuple(map(str, entry["rows"])), tuple(map(str, entry["cols"]))
        if not rows or not cols:  # e.g. no θ^s on a task whose factors all act on the reward
            continue
        values = np.asarray(entry["values"], dtype=np.float64).reshape(len(rows), len(cols))
        probs = np.asarray(entry.get("probs", entry["values"]), dtype=np.float64)
        if probs.shape != values.shape:
            raise ValueError(f"mask {key}: probs {probs.shape} and values {values.shape} differ")
        parsed.append(Mask(key, rows, cols, values, probs))
    if not parsed:
        raise ValueError(f"every mask of the graph is empty: {sorted(masks)}")
    return parsed


def _text_size(text: str) -> tuple[int, int]:
    (width, height), baseline = cv2.getTextSize(text, _FONT, _SCALE, 1)
    return width, height + baseline


def _put(image: np.ndarray, text: str, x: int, y: int) -> None:
    """Draw `text` with its top-left corner at (x, y)."""
    height = _text_size(text)[1]
    cv2.putText(image, text, (x, y + height - 3), _FONT, _SCALE, _TEXT, 1, cv2.LINE_AA)


def mask_panel(mask: Mask, cell: int = 14) -> np.ndarray:
    """One labelled heatmap `(H, W, 3)` uint8: σ(logit) in viridis, present edges outlined.

    Title on top, parent (column) names written vertically above the cells, child (row) names
    on the left, a 0–1 colour bar below.
    """
    row_width = max(_text_size(name)[0] for name in mask.rows) + 6
    col_height = max(_text_size(name)[0] for name in mask.cols) + 6
    title = f"{mask.key}   rows: {mask.child_group} (child), cols: {mask.parent_group} (parent)"
    title_height = _text_size(title)[1] + 6
    grid_w, grid_h = cell * len(mask.cols), cell * len(mask.rows)
    bar_note = "1  (outlined: edge present)"
    width = max(row_width + grid_w, _text_size(title)[0], row_width + 104 + _text_size(bar_note)[0])
    width += 8
    height = title_height + col_height + grid_h + 24
    panel = np.full((height, width, 3), _BACKGROUND, np.uint8)
    _put(panel, title, 4, 2)
    labels = np.full((_text_size("Ag")[1] + 2, col_height, 3), _BACKGROUND, np.uint8)
    top = title_height + col_height
    for j, name in enumerate(mask.cols):
        strip = labels.copy()
        _put(strip, name, 2, 0)
        rotated = np.rot90(strip)  # text now reads bottom to top
        x = row_width + j * cell + (cell - rotated.shape[1]) // 2
        x0 = max(x, 0)
        w = min(rotated.shape[1], width - x0)
        panel[title_height:top, x0:x0 + w] = rotated[:, :w]
    for i, name in enumerate(mask.rows):
        text_w, text_h = _text_size(name)
        _put(panel, name, row_width - text_w - 4, top + i * cell + (cell - text_h) // 2 + 1)
    colours = cv2.applyColorMap(
        (np.clip(mask.probs, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS
    )[..., ::-1]
    cells = np.repeat(np.repeat(colours, cell, axis=0), cell, axis=1)
    panel[top:top + grid_h, row_width:row_width + grid_w] = cells
    for i, j in zip(*np.nonzero(mask.values > 0.5), strict=True):
        x, y = row_width + j * cell, top + i * cell
        cv2.rectangle(panel, (x + 1, y + 1), (x + cell - 2, y + cell - 2), (255, 255, 255), 1)
    bar = cv2.applyColorMap(np.linspace(0, 255, 100).astype(np.uint8)[None], cv2.COLORMAP_VIRIDIS)
    bar_y = top + grid_h + 6
    panel[bar_y:bar_y + 8, row_width:row_width + 100] = np.repeat(bar[..., ::-1], 8, axis=0)
    _put(panel, "0", row_width - 12, bar_y - 2)
    _put(panel, bar_note, row_width + 104, bar_y - 2)
    return panel


def mask_figure(masks: Sequence[Mask], legend: str = "", max_width: int = 1600,
                gap: int = 16) -> np.ndarray:
    """All mask panels packed into rows no wider than `max_width`, `legend` below: `(H, W, 3)`."""
    rows: list[list[np.ndarray]] = [[]]
    for panel in (mask_panel(mask) for mask in masks):
        used = sum(p.shape[1] + gap for p in rows[-1])
        if rows[-1] and used + panel.shape[1] > max_width:
            rows.append([])
        rows[-1].append(panel)
    legend_height = _text_size(legend)[1] + 8 if legend else 0
    width = max(max(sum(p.shape[1] + gap for p in row) for row in rows),
                _text_size(legend)[0] + 8)
    height = sum(max(p.shape[0] for p in row) + gap for row in rows) + legend_height
    figure = np.full((height, width, 3), _BACKGROUND, np.uint8)
    y = 0
    for row in rows:
        x = 0
        for panel in row:
            figure[y:y + panel.shape[0], x:x + panel.shape[1]] = panel
            x += panel.shape[1] + gap
        y += max(p.shape[0] for p in row) + gap
    if legend:
        _put(figure, legend, 4, y + 2)
    return figure


@dataclass(frozen=True)
class CausalGraph:
    """Nodes and directed edges of the learned graph, ready for rr.GraphNodes / rr.GraphEdges."""

    node_ids: list[str]
    labels: list[str]
    colours: list[tuple[int, int, int]]
    positions: list[tuple[float, float]]
    edges: list[tuple[str, str]]


def causal_graph(masks: Sequence[Mask], s_min: Sequence[str], theta_min: Sequence[str],
                 spacing: float = 80.0, max_states: int = MAX_SHOWN_STATES) -> CausalGraph:
    """Nodes `group:name` for every row and column, edges where `values` is 1.

    With more than `max_states` states and a non-empty s^min, only s^min and the states with an
    s→s edge into it are drawn; the rest become one node `s:others` labelled with their number,
    their edges redirected to it (and dropped between two of them).

    θ^r reaches the reward fully connected (appendix B.3), so each θ^r node gets an edge to r.
    Self-edges (s_i,t−1 → s_i,t) stay as loops. Layout: the states on a circle (so that s→s edges
    are chords, not overlapping segments of a line), θ in a row above, actions below, reward to
    the right and the observation to the left.
    """
    groups: dict[str, list[str]] = {}
    edges: list[tuple[str, str]] = []

    def node(group: str, name: str) -> str:
        names = groups.setdefault(group, [])
        if name not in names:
            names.append(name)
        return f"{group}:{name}"

    for mask in masks:
        parents = [node(mask.parent_group, name) for name in mask.cols]
        children = [node(mask.child_group, name) for name in mask.rows]
        for i, j in zip(*np.nonzero(mask.values > 0.5), strict=True):
            edges.append((parents[j], children[i]))
    if "theta_r" in groups:
        reward = node("r", "r")
        edges += [(f"theta_r:{name}", reward) for name in groups["theta_r"]]
    labels_of: dict[str, str] = {}
    if len(groups.get("s", [])) > max_states and s_min:
        edges = _collapse_states(groups, edges, masks, s_min, labels_of)
    highlighted = {("s", name) for name in s_min}
    highlighted |= {(g, name) for g in ("theta_s", "theta_r") for name in theta_min}
    positions = _layout(groups, spacing)
    ids, labels, colours, points = [], [], [], []
    for group, names in groups.items():
        for name in names:
            ids.append(f"{group}:{name}")
            labels.append(labels_of.get(f"{group}:{name}", name))
            points.append(positions[(group, name)])
            if (group, name) in highlighted:
                colours.append(COLOURS["s_min" if group == "s" else "theta_min"])
            else:
                colours.append(COLOURS.get(group, COLOURS["o"]))
    return CausalGraph(ids, labels, colours, points, edges)


def _collapse_states(groups: dict[str, list[str]], edges: list[tuple[str, str]],
                     masks: Sequence[Mask], s_min: Sequence[str],
                     labels_of: dict[str, str]) -> list[tuple[str, str]]:
    """Keep s^min and its s→s parents in `groups["s"]`, merge the rest into `s:others`."""
    kept = set(s_min)
    for mask in masks:
        if mask.parent_group == mask.child_group == "s":
            for i, j in zip(*np.nonzero(mask.values > 0.5), strict=True):
                if mask.rows[i] in s_min:
                    kept.add(mask.cols[j])
    hidden = {f"s:{name}" for name in groups["s"] if name not in kept}
    if not hidden:
        return edges
    groups["s"] = [name for name in groups["s"] if name in kept] + [OTHERS]
    merged = f"s:{OTHERS}"
    labels_of[merged] = f"{len(hidden)} other states"
    redirected = [(merged if a in hidden else a, merged if b in hidden else b) for a, b in edges]
    return list(dict.fromkeys(edge for edge in redirected if edge != (merged, merged)))


def _layout(groups: Mapping[str, Sequence[str]], spacing: float) -> dict[tuple[str, str],
                                                                          tuple[float, float]]:
    """Fixed node positions (x right, y down) so that the picture is the same at every step."""
    states = list(groups.get("s", []))
    radius = max(len(states) * spacing / (2 * np.pi), spacing)
    positions: dict[tuple[str, str], tuple[float, float]] = {}
    for index, name in enumerate(states):
        angle = -np.pi / 2 + 2 * np.pi * index / max(len(states), 1)
        positions[("s", name)] = (radius * float(np.cos(angle)), radius * float(np.sin(angle)))
    rows = {"theta": [(g, n) for g in ("theta_s", "theta_r") for n in groups.get(g, [])],
            "a": [("a", n) for n in groups.get("a", [])]}
    for row, y in (("theta", -radius - 1.6 * spacing), ("a", radius + 1.6 * spacing)):
        for index, key in enumerate(rows[row]):
            positions[key] = ((index - (len(rows[row]) - 1) / 2) * spacing * 1.2, y)
    for group, names in groups.items():
        for index, name in enumerate(names):
            if group not in ("s", "a", "theta_s", "theta_r"):
                side = -1.0 if group == "o" else 1.0
                positions[(group, name)] = (side * (radius + 2.0 * spacing), index * spacing)
    return positions
