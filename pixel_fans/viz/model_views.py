"""What a run shows in Rerun at a step: frames beside the model's reconstruction and one-step
prediction, inferred θ against the truth, and (Sawyer) goal and end-effector points.

`rerun_sink` is the `run.logger.SinkFactory` that `pixel_fans.train` hands the training loop:
the run layer reaches Rerun only through it."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pixel_fans.agent.perception import Percept
from pixel_fans.encoders.cnn import frames_to_uint8
from pixel_fans.envs.spec import EnvSpec
from pixel_fans.model import FNVAE
from pixel_fans.run.config import TrainConfig
from pixel_fans.viz.recorder import RerunRecorder
from pixel_fans.viz.recording_files import unused_path

HAND = ("hand_x", "hand_y", "hand_z")


def build_recorder(config: TrainConfig, spec: EnvSpec, run_dir: Path, model: FNVAE | None,
                   recording_id: str | None = None) -> RerunRecorder | None:
    """The run's recorder from the Rerun flags (None with --no-rerun); `recording_id` as in
    `RerunRecorder` (a resumed run passes its first part's)."""
    if not config.run.rerun:
        return None
    save_path = Path(config.run.rerun_save) if config.run.rerun_save else run_dir / "recording.rrd"
    return RerunRecorder(
        save_path=unused_path(save_path), spawn=config.run.rerun_spawn,
        connect=config.run.rerun_connect,
        recording_name=f"{spec.task}-{config.method}-{config.run.seed}",
        state_names=spec.state_names, theta_s_names=spec.theta_s_names,
        theta_r_names=spec.theta_r_names,
        latent_theta_s=model.dims.theta_s_dim if model is not None else 0,
        latent_theta_r=model.dims.theta_r_dim if model is not None else 0,
        show_positions=spec.state_names[:3] == HAND, recording_id=recording_id,
    )


class RerunSink:
    """A run's `RerunRecorder` as the training loop's `Sink`: the step views need the model."""

    def __init__(self, recorder: RerunRecorder, model: FNVAE | None, spec: EnvSpec) -> None:
        self.recorder, self.model, self.spec = recorder, model, spec
        self.recording_id: str | None = recorder.recording_id

    def set_time(self, step: int, episode: int) -> None:
        self.recorder.set_time(step, episode)

    def log_scalars(self, values: Mapping[str, float]) -> None:
        self.recorder.log_scalars(values)

    def log_graph(self, graph: Mapping[str, Any]) -> None:
        self.recorder.log_graph(graph)

    def log_step(self, obs: np.ndarray, action: np.ndarray, percept: Percept,
                 info: dict[str, Any]) -> None:
        log_step_views(self.recorder, self.model, self.spec, obs, action, percept, info)

    def log_theta(self, percept: Percept, info: dict[str, Any]) -> None:
        if percept.theta_s is not None and percept.theta_r is not None:
            self.recorder.log_theta(percept.theta_s, percept.theta_r, info.get("theta", {}))

    def close(self) -> None:
        self.recorder.close()


def rerun_sink(config: TrainConfig, spec: EnvSpec, run_dir: Path, model: FNVAE | None,
               recording_id: str | None) -> RerunSink | None:
    """The training run's Rerun sink from its flags (None with --no-rerun)."""
    recorder = build_recorder(config, spec, run_dir, model, recording_id)
    return None if recorder is None else RerunSink(recorder, model, spec)


@torch.no_grad()
def _decoded_frames(model: FNVAE, percept: Percept, action: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Newest frame of the reconstruction of s_t and of the prediction of o_{t+1}."""
    device = model.reward_loc.device
    state = torch.as_tensor(percept.state, device=device)[None]
    theta_s = torch.as_tensor(percept.theta_s, device=device)[None]
    act = torch.as_tensor(action, dtype=torch.float32, device=device)[None]
    masks = {key: model.masks.binary(key) for key in model.masks.specs}
    reconstruction = frames_to_uint8(model.decode(state, masks))[0, -1]
    prediction = frames_to_uint8(model.predict_observation(state, act, theta_s))[0, -1]
    return reconstruction.cpu().numpy(), prediction.cpu().numpy()


def log_step_views(recorder: RerunRecorder, model: FNVAE | None, spec: EnvSpec,
                   obs: np.ndarray, action: np.ndarray, percept: Percept,
                   info: dict[str, Any]) -> None:
    """Log the step's pictures and θ (the recorder's time must be set by the caller)."""
    if spec.pixels:
        reconstruction = prediction = None
        if model is not None:
            model.eval()
            reconstruction, prediction = _decoded_frames(model, percept, action)
        recorder.log_frames(np.asarray(obs)[-1], reconstruction, prediction)
    if percept.theta_s is not None and percept.theta_r is not None:
        recorder.log_theta(percept.theta_s, percept.theta_r, info.get("theta", {}))
    if spec.state_names[:3] == HAND:
        state = info["state"] if spec.pixels else obs
        goal = info.get("goal")
        recorder.log_positions(None if goal is None else np.asarray(goal),
                               np.asarray(state)[:3])
