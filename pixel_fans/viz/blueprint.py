"""The default Rerun blueprint: how a pixel_fans recording opens in the viewer.

The layout follows what people look at first when they judge a world model, top to bottom:
frames | reconstructions | predictions (one row per camera), inferred θ against the true factors,
returns and losses, then the learned masks and causal graph. Every view has a fixed name
(`view_names()`), and so has every row of views (`container_names()`: `frames`, `theta`,
`training`, `structure`); `python -m pixel_fans.viz RUN --screenshot OUT.png --view NAME` refers
to either.

The entity paths written by `RerunRecorder` are defined here too, so that the views and the logger
cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

FRAME_KINDS = ("observation", "reconstruction", "prediction")
"""The three images logged per camera, left to right in the frames row."""

TIMELINES = ("step", "episode")
"""`step`: global env step; `episode`: episode index. Every logged row carries both."""

THETA_S_PATH = "theta/s"
THETA_R_PATH = "theta/r"
MASKS_PATH = "masks"
MASK_FIGURE_PATH = "masks/heatmaps"
GRAPH_PATH = "graph"
POSITIONS_PATH = "positions"


def frame_path(camera: str, kind: str) -> str:
    """Entity of one image: `frames/<camera>/<kind>`, kind in `FRAME_KINDS`."""
    return f"frames/{camera}/{kind}"


def frame_view_name(camera: str, kind: str, cameras: Sequence[str]) -> str:
    """`observation`, ... for a single camera; `observation/<camera>` when there are several."""
    return kind if len(cameras) == 1 else f"{kind}/{camera}"


SCALAR_VIEWS: dict[str, list[str]] = {
    "returns": ["+ train/**", "+ eval/**", "- train/success", "- eval/success"],
    "success": ["+ train/success", "+ eval/success"],
    "losses": ["+ loss/**"],
    "sac": ["+ sac/**"],
    "perf": ["+ perf/**"],
}
"""Time-series views of the training scalars, by name: the content queries of each."""


def view_names(cameras: Sequence[str] = ("main",), show_positions: bool = False) -> list[str]:
    """Every view name of `build_blueprint(cameras, show_positions)`, in layout order."""
    names = [frame_view_name(c, k, cameras) for c in cameras for k in FRAME_KINDS]
    names += ["theta_s", "theta_r", *SCALAR_VIEWS, "masks", "graph"]
    if show_positions:
        names.append("positions")
    return names


def container_names(cameras: Sequence[str] = ("main",)) -> list[str]:
    """The named groups of views (rows of the layout): a screenshot can show one of them."""
    rows = [f"frames/{camera}" for camera in cameras] if len(cameras) > 1 else []
    return ["frames", *rows, "theta", "training", "structure"]


def build_blueprint(
    cameras: Sequence[str] = ("main",), show_positions: bool = False
) -> rrb.Blueprint:
    """The blueprint stored with a recording (`rec.save(path, default_blueprint=...)`).

    cameras: one frames row per camera. show_positions: add the 3-D view of the goal and the
    end effector (Sawyer tasks); other tasks leave it out instead of showing an empty view.
    """
    if not cameras:
        raise ValueError("build_blueprint needs at least one camera name")
    frame_rows = [
        rrb.Horizontal(
            *[
                rrb.Spatial2DView(
                    name=frame_view_name(camera, kind, cameras), origin=frame_path(camera, kind)
                )
                for kind in FRAME_KINDS
            ],
            name="frames" if len(cameras) == 1 else f"frames/{camera}",
        )
        for camera in cameras
    ]
    frames = frame_rows[0] if len(frame_rows) == 1 else rrb.Vertical(*frame_rows, name="frames")
    theta = rrb.Horizontal(
        rrb.TimeSeriesView(name="theta_s", origin=THETA_S_PATH),
        rrb.TimeSeriesView(name="theta_r", origin=THETA_R_PATH),
        name="theta",
    )
    training = rrb.Horizontal(
        *[
            rrb.TimeSeriesView(name=name, origin="/", contents=query)
            for name, query in SCALAR_VIEWS.items()
        ],
        name="training",
    )
    structure_views: list[rrb.View] = [
        rrb.Spatial2DView(name="masks", origin=MASKS_PATH, contents=[f"+ {MASK_FIGURE_PATH}"]),
        rrb.GraphView(name="graph", origin=GRAPH_PATH),
    ]
    if show_positions:
        structure_views.append(rrb.Spatial3DView(name="positions", origin=POSITIONS_PATH))
    structure = rrb.Horizontal(*structure_views, name="structure")
    return rrb.Blueprint(
        rrb.Vertical(frames, theta, training, structure, row_shares=[3, 2, 2, 3]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="step", play_state="following"),
    )
