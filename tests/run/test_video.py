"""save_video writes an MP4 that OpenCV reads back: same frame count, size and colours."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pixel_fans.envs import make_env
from pixel_fans.run.video import save_video


def cheetah_frames(count: int) -> list[np.ndarray]:
    env, _ = make_env("half_cheetah_wind_aep", pixels=True, image_size=32, frame_stack=1, seed=0)
    obs, _ = env.reset()
    rng = np.random.default_rng(0)
    frames = [obs[-1]]
    while len(frames) < count:
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape))
        frames.append(obs[-1])
    env.close()
    return frames


def test_episode_round_trips_through_mp4(tmp_path: Path) -> None:
    frames = cheetah_frames(20)
    path = save_video(frames, tmp_path / "videos" / "eval_0.mp4", fps=10)
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened()
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    decoded = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        decoded.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    capture.release()
    assert len(decoded) == len(frames)
    assert decoded[0].shape == (32, 32, 3)
    original, back = np.stack(frames).astype(float), np.stack(decoded).astype(float)
    assert np.abs(original - back).mean() < 10.0  # lossy mp4v (measured 4.4), same pictures
    assert path.stat().st_size < 100_000


def test_colours_stay_in_rgb_order(tmp_path: Path) -> None:
    """The cheetah scene is nearly grey, so channel order is checked on a red-tinted copy."""
    frames = cheetah_frames(4)
    tinted = [np.concatenate([np.full_like(f[:, :16], (230, 20, 20)), f[:, 16:]], axis=1)
              for f in frames]
    capture = cv2.VideoCapture(str(save_video(tinted, tmp_path / "red.mp4")))
    ok, frame = capture.read()
    capture.release()
    assert ok
    red, green, blue = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)[8:24, 2:12].reshape(-1, 3).mean(0)
    assert red > 180 and green < 70 and blue < 70, (red, green, blue)


def test_bad_frames_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least one frame"):
        save_video([], tmp_path / "a.mp4")
    with pytest.raises(ValueError, match=r"obs\[-1\]"):
        save_video([np.zeros((4, 32, 32, 3), np.uint8)], tmp_path / "b.mp4")
    with pytest.raises(ValueError, match="frame 1"):
        save_video([np.zeros((32, 32, 3), np.uint8), np.zeros((16, 16, 3), np.uint8)],
                   tmp_path / "c.mp4")
