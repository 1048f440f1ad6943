"""The learned causal graph as data, the compact selection s^min / θ^min, and graph.json.

Masks are stored as `(children, parents)` matrices: rows are the affected variables, columns their
parents. Compact representation (B.2): s_i ∈ s^min iff a directed path s_i → … → r exists in the
learned DBN, i.e. s_i is an ancestor of r through c^{s→r} and any chain of C^{s→s} edges (full
ancestry, not one hop). θ^s_j ∈ θ^min iff θ^s_j reaches some s_i ∈ s^min through C^{θs→s}, or
reaches such a θ^s_k through C^{θs→θs} (θ at one change point drives θ at the next); every θ^r
dimension is in θ^min because θ^r reaches the reward fully connected (B.3).

graph.json has the shape
`{"masks": {name: {"rows": [...], "cols": [...], "values": [[0|1, ...], ...],
"probs": [[p, ...], ...]}, ...}, "s_min": [...], "theta_min": [...]}`
with names `s0.., a0.., theta_s0.., theta_r0.., r, o`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pixel_fans.envs.graph_paths import reward_ancestors, theta_ancestors

GRAPH_MASKS = (
    "s->s", "a->s", "theta_s->s", "s->r", "a->r", "theta_s->theta_s", "theta_r->theta_r", "s->o",
)


@dataclass(frozen=True)
class MaskData:
    """One learned mask: names, binary values and edge probabilities, `(len(rows), len(cols))`."""

    rows: tuple[str, ...]
    cols: tuple[str, ...]
    values: np.ndarray
    """int 0/1 matrix."""
    probs: np.ndarray
    """float σ(logit) matrix."""

    def to_json(self) -> dict[str, Any]:
        return {
            "rows": list(self.rows),
            "cols": list(self.cols),
            "values": self.values.astype(int).tolist(),
            "probs": np.round(self.probs.astype(float), 6).tolist(),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> MaskData:
        values = np.asarray(data["values"], dtype=int).reshape(len(data["rows"]), len(data["cols"]))
        probs = np.asarray(data.get("probs", values), dtype=float).reshape(values.shape)
        return cls(tuple(data["rows"]), tuple(data["cols"]), values, probs)


@dataclass(frozen=True)
class LearnedGraph:
    """All masks of one model by graph.json name, with the compact selection derived from them."""

    masks: dict[str, MaskData]

    @property
    def s_min_indices(self) -> list[int]:
        """Indices of s^min in the state vector."""
        return reward_ancestors(self.masks["s->s"].values, self.masks["s->r"].values)

    @property
    def theta_s_min_indices(self) -> list[int]:
        """Indices of the θ^s dimensions in θ^min."""
        return theta_ancestors(
            self.masks["theta_s->s"].values,
            self.masks["theta_s->theta_s"].values,
            self.s_min_indices,
        )

    @property
    def theta_r_min_indices(self) -> list[int]:
        """Indices of the θ^r dimensions in θ^min (all of them: θ^r → r is fully connected)."""
        return list(range(len(self.masks["theta_r->theta_r"].rows)))

    @property
    def s_min(self) -> list[str]:
        cols = self.masks["s->r"].cols
        return [cols[i] for i in self.s_min_indices]

    @property
    def theta_min(self) -> list[str]:
        ts = self.masks["theta_s->theta_s"].rows
        tr = self.masks["theta_r->theta_r"].rows
        return [ts[i] for i in self.theta_s_min_indices] + [tr[i] for i in self.theta_r_min_indices]

    def to_json(self) -> dict[str, Any]:
        """The graph.json dict."""
        ordered = [name for name in GRAPH_MASKS if name in self.masks]
        return {
            "masks": {name: self.masks[name].to_json() for name in ordered},
            "s_min": self.s_min,
            "theta_min": self.theta_min,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> LearnedGraph:
        return cls({name: MaskData.from_json(mask) for name, mask in data["masks"].items()})

    def save(self, path: str | Path) -> Path:
        """Write graph.json (indented) and return its path."""
        path = Path(path)
        path.write_text(json.dumps(self.to_json(), indent=1) + "\n")
        return path

    @classmethod
    def load(cls, path: str | Path) -> LearnedGraph:
        return cls.from_json(json.loads(Path(path).read_text()))
