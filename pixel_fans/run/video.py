"""Evaluation episodes as small MP4 files, for people who share results outside Rerun.

OpenCV's pip wheel (opencv-python-headless 5.1) writes MPEG-4 Part 2 (`mp4v`) into an .mp4
container; it has no H.264 encoder (`avc1` fails to open here). `mp4v` plays in VLC, mpv, ffmpeg
and most desktop players, not in every browser: convert with `ffmpeg -i in.mp4 -c:v libx264` for
the web.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

FOURCC = "mp4v"


def save_video(frames: Sequence[np.ndarray], path: Path, fps: int = 20) -> Path:
    """Write RGB frames, each uint8 `(H, W, 3)` of one size, to an MP4 file at `path`.

    Returns the path. Raises ValueError for no frames, frames of another shape or dtype, or
    fps < 1, and OSError when OpenCV cannot open or write the file.
    """
    if len(frames) == 0:
        raise ValueError("save_video needs at least one frame")
    if fps < 1:
        raise ValueError(f"fps must be >= 1, got {fps}")
    first = np.asarray(frames[0])
    if first.ndim != 3 or first.shape[2] != 3 or first.dtype != np.uint8:
        raise ValueError(
            f"frames must be uint8 (H, W, 3) RGB, got {first.dtype} {first.shape} "
            "(for a stacked observation (k, H, W, 3) pass its newest frame obs[-1])"
        )
    height, width = first.shape[:2]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fourcc = cv2.VideoWriter.fourcc(*FOURCC)
    writer = cv2.VideoWriter(str(path), fourcc, float(fps), (width, height))
    if not writer.isOpened():
        raise OSError(f"OpenCV could not open {path} for writing with fourcc {FOURCC!r}")
    try:
        for index, frame in enumerate(frames):
            frame = np.asarray(frame)
            if frame.shape != first.shape or frame.dtype != np.uint8:
                raise ValueError(
                    f"frame {index} is {frame.dtype} {frame.shape}, expected uint8 {first.shape}"
                )
            writer.write(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
    if not path.exists() or path.stat().st_size == 0:
        raise OSError(f"OpenCV wrote nothing to {path}")
    return path
