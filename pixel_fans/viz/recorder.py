"""`RerunRecorder`: what training and replay write to a Rerun recording (rerun-sdk 0.41).

One `rr.RecordingStream` per recorder (never the global one), written to a .rrd file
(`save_path`), a spawned viewer (`spawn`) and/or a running viewer (`connect`), with the blueprint
of `blueprint.py` stored alongside. Timelines: `step` (global env step) and `episode`. `sinks.py`
decides which of those can work without stalling; each one that cannot warns once
(RuntimeWarning) and the run goes on. `close()` flushes and closes; it is idempotent and
registered with `atexit`, so an exit, including one by Ctrl-C's KeyboardInterrupt, still leaves
a complete file.
"""

from __future__ import annotations

import atexit
import uuid
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import cv2
import numpy as np
import rerun as rr

import pixel_fans.viz.blueprint as bp
from pixel_fans.viz.graph import causal_graph, mask_figure, parse_masks
from pixel_fans.viz.sinks import open_sinks

APPLICATION_ID = "pixel_fans"
FLUSH_TIMEOUT_S = 10.0
_INFERRED_COLOURS = [(80, 160, 255), (120, 220, 255), (60, 110, 220), (160, 200, 255)]
_TRUE_COLOURS = [(255, 150, 40), (255, 90, 90), (255, 210, 80), (230, 120, 200)]
_GOAL_COLOUR, _HAND_COLOUR = (60, 200, 90), (255, 150, 40)


class RerunRecorder:
    """Logs frames, θ, scalars, masks, the causal graph and positions to one Rerun recording.

    save_path: the .rrd file (None: no file). spawn: open a viewer (skipped with one warning when
    there is no display). connect: stream to a running viewer at PORT, HOST:PORT or URL.
    state_names / theta_s_names / theta_r_names: the task's names (`EnvSpec`), stored as the
    recording's `task` property; the true factors given to `log_theta` are split into θ^s and
    θ^r by these names. latent_theta_s/_r: sizes of
    the inferred θ^s, θ^r (for the series names). cameras: one frames row per camera in the
    blueprint. show_positions: add the 3-D goal / end-effector view (Sawyer tasks).
    recording_id: the Rerun recording id (default a new one); files written under one id open in
    the viewer as one recording, which is how a resumed run continues its first file.
    """

    def __init__(
        self,
        *,
        save_path: Path | None,
        spawn: bool = False,
        connect: str | None = None,
        recording_name: str = "pixel_fans",
        state_names: Sequence[str] = (),
        theta_s_names: Sequence[str] = (),
        theta_r_names: Sequence[str] = (),
        latent_theta_s: int = 0,
        latent_theta_r: int = 0,
        cameras: Sequence[str] = ("main",),
        show_positions: bool = False,
        recording_id: str | None = None,
    ) -> None:
        self.save_path = None if save_path is None else Path(save_path)
        self.state_names = tuple(state_names)
        self.theta_s_names = tuple(theta_s_names)
        self.theta_r_names = tuple(theta_r_names)
        self.cameras = tuple(cameras)
        self.blueprint = bp.build_blueprint(self.cameras, show_positions)
        self.warnings: list[str] = []
        self._closed = False
        self._episode = -1
        self._trail: list[np.ndarray] = []
        self.recording_id = recording_id or str(uuid.uuid4())
        self._rec: rr.RecordingStream | None = rr.RecordingStream(
            APPLICATION_ID, recording_id=self.recording_id
        )
        urls = open_sinks(self._rec, save_path=self.save_path, spawn=spawn, connect=connect,
                          blueprint=self.blueprint, warn=self._warn)
        self.viewer_urls: list[str] = urls or []
        if urls is None:
            self._rec = None
            return
        self._rec.send_recording_name(recording_name)
        self._rec.send_property("task", rr.AnyValues(
            state_names=list(self.state_names) or None, cameras=list(self.cameras),
            theta_s_names=list(self.theta_s_names) or None,
            theta_r_names=list(self.theta_r_names) or None))
        self._style_theta_series(latent_theta_s, latent_theta_r)
        atexit.register(self.close)

    def _warn(self, message: str) -> None:
        self.warnings.append(message)
        warnings.warn(message, RuntimeWarning, stacklevel=2)

    @property
    def enabled(self) -> bool:
        """False once closed, or when there was nothing to record to."""
        return self._rec is not None and not self._closed

    # --- logging ---------------------------------------------------------------------------------

    def _style_theta_series(self, p: int, q: int) -> None:
        assert self._rec is not None
        for path, count, symbol in ((bp.THETA_S_PATH, p, "θ^s"), (bp.THETA_R_PATH, q, "θ^r")):
            for i in range(count):
                colour = _INFERRED_COLOURS[i % len(_INFERRED_COLOURS)]
                self._rec.log(f"{path}/inferred_{i}",
                              rr.SeriesLines(names=f"inferred {symbol}[{i}]", colors=colour),
                              static=True)
        for path, names in ((bp.THETA_S_PATH, self.theta_s_names),
                            (bp.THETA_R_PATH, self.theta_r_names)):
            for i, name in enumerate(names):
                colour = _TRUE_COLOURS[i % len(_TRUE_COLOURS)]
                self._rec.log(f"{path}/true_{name}",
                              rr.SeriesLines(names=f"true {name}", colors=colour, widths=2.0),
                              static=True)

    def set_time(self, step: int, episode: int) -> None:
        """Put every following row at global env step `step` of episode `episode`."""
        if self.enabled:
            assert self._rec is not None
            self._rec.set_time("step", sequence=int(step))
            self._rec.set_time("episode", sequence=int(episode))
            if int(episode) != self._episode:
                self._episode, self._trail = int(episode), []

    def log_scalars(self, values: Mapping[str, float]) -> None:
        """One rr.Scalars row per key; the key is the entity path (`loss/rec_obs`, ...)."""
        if not self.enabled:
            return
        assert self._rec is not None
        for key, value in values.items():
            self._rec.log(key, rr.Scalars(float(value)))

    def log_frames(self, observation: np.ndarray, reconstruction: np.ndarray | None,
                   prediction: np.ndarray | None, camera: str = "main") -> None:
        """The newest observed frame beside the model's reconstruction and one-step prediction.

        Each uint8 `(H, W, 3)`; None leaves that image out (e.g. before the model exists).
        """
        if not self.enabled:
            return
        assert self._rec is not None
        images = zip(bp.FRAME_KINDS, (observation, reconstruction, prediction), strict=True)
        for kind, image in images:
            if image is None:
                continue
            image = np.asarray(image)
            if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
                raise ValueError(f"{kind} must be uint8 (H, W, 3), got {image.dtype} {image.shape}"
                                 " (a stacked observation (k, H, W, 3): pass obs[-1])")
            self._rec.log(bp.frame_path(camera, kind),
                          rr.Image(image, magnification_filter="Nearest"))

    def log_theta(self, inferred_s: np.ndarray, inferred_r: np.ndarray,
                  true: Mapping[str, float]) -> None:
        """Inferred θ^s `(p,)`, θ^r `(q,)` and the true factors (`info["theta"]`), one plot each.

        Entities `theta/s/inferred_<i>`, `theta/s/true_<name>`, and the same under `theta/r`.
        """
        if not self.enabled:
            return
        assert self._rec is not None
        unknown = [n for n in true if n not in self.theta_s_names + self.theta_r_names]
        if unknown:
            raise ValueError(f"true factors {unknown} are in neither theta_s_names "
                             f"{self.theta_s_names} nor theta_r_names {self.theta_r_names}")
        for path, values in ((bp.THETA_S_PATH, inferred_s), (bp.THETA_R_PATH, inferred_r)):
            for i, inferred in enumerate(np.asarray(values, dtype=np.float64).reshape(-1)):
                self._rec.log(f"{path}/inferred_{i}", rr.Scalars(float(inferred)))
        for name, value in true.items():
            path = bp.THETA_R_PATH if name in self.theta_r_names else bp.THETA_S_PATH
            self._rec.log(f"{path}/true_{name}", rr.Scalars(float(value)))

    def log_graph(self, graph: Mapping[str, Any]) -> None:
        """The learned structure, in graph.json's shape (see `viz/graph.py`).

        `masks/heatmaps`: all masks as one labelled figure (PNG-encoded: a raw figure of
        ~1 MP per call would dominate the file); `masks/<X>_to_<Y>`: each mask's
        probabilities as rr.Tensor (child, parent) for exact values; `graph`: rr.GraphNodes and
        directed rr.GraphEdges with s^min (orange), θ^min (red) and the reward node (green).
        """
        if not self.enabled:
            return
        assert self._rec is not None
        masks = parse_masks(graph)
        s_min = [str(n) for n in graph.get("s_min", [])]
        theta_min = [str(n) for n in graph.get("theta_min", [])]
        legend = f"s_min: {', '.join(s_min) or '-'}    theta_min: {', '.join(theta_min) or '-'}"
        figure = mask_figure(masks, legend=legend)
        ok, png = cv2.imencode(".png", np.ascontiguousarray(figure[..., ::-1]))
        if not ok:
            raise RuntimeError(f"OpenCV could not encode the mask figure {figure.shape} as PNG")
        self._rec.log(bp.MASK_FIGURE_PATH, rr.EncodedImage(contents=png.tobytes(),
                                                           media_type="image/png"))
        for mask in masks:
            path = f"{bp.MASKS_PATH}/{mask.key.replace('->', '_to_')}"
            dims = [f"child ({mask.child_group})", f"parent ({mask.parent_group})"]
            self._rec.log(path, rr.Tensor(mask.probs.astype(np.float32), dim_names=dims,
                                          value_range=(0.0, 1.0)))
        nodes = causal_graph(masks, s_min, theta_min)
        self._rec.log(
            bp.GRAPH_PATH,
            rr.GraphNodes(nodes.node_ids, labels=nodes.labels, colors=nodes.colours,
                          positions=nodes.positions, show_labels=True),
            rr.GraphEdges(nodes.edges, graph_type="directed"),
        )

    def log_positions(self, goal: np.ndarray | None, end_effector: np.ndarray | None) -> None:
        """Goal and end-effector positions `(3,)` as 3-D points (Sawyer tasks); None skips one.

        The end effector's path since the episode began is drawn too (`positions/path`): two
        lone points give the 3-D view no sense of scale or of what the arm did.
        """
        if not self.enabled:
            return
        assert self._rec is not None
        if goal is not None:
            self._rec.log(f"{bp.POSITIONS_PATH}/goal",
                          rr.Points3D(np.asarray(goal, np.float32).reshape(1, 3), radii=0.01,
                                      colors=_GOAL_COLOUR, labels="goal"))
        if end_effector is not None:
            hand = np.asarray(end_effector, np.float32).reshape(1, 3)
            self._trail.append(hand[0])
            self._rec.log(f"{bp.POSITIONS_PATH}/end_effector",
                          rr.Points3D(hand, radii=0.01, colors=_HAND_COLOUR, labels="hand"))
            self._rec.log(f"{bp.POSITIONS_PATH}/path",
                          rr.LineStrips3D([np.stack(self._trail)], colors=_HAND_COLOUR,
                                          radii=0.002))

    # --- closing ---------------------------------------------------------------------------------

    def close(self) -> None:
        """Flush and close every sink (the .rrd gets its footer); safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)
        if self._rec is None:
            return
        try:
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except RuntimeError as error:  # a viewer that went away: the file sink still flushed
            self._warn(f"rerun: flushing the recording failed ({error})")
        self._rec.disconnect()

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()
