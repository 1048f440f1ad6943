"""Segment mates (`FNVAEConfig.segment_mates`): steps of the change segments of a window's steps
whose rewards and transitions those segments' θ must also explain.

The replay is filled from the real generated process (`generated_fnmdp`) with its own change
points: within-episode (a segment every 10 steps) and continuous (a segment per step); a small
capacity makes it wrap and keep an open episode.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pixel_fans.agent import ReplayBuffer
from pixel_fans.agent.perception import change_point
from pixel_fans.envs import make_env
from pixel_fans.model import FNVAE, FNVAEConfig
from pixel_fans.model.config import resolve_dims
from pixel_fans.model.objective import fnvae_loss
from pixel_fans.model.training import to_model_batch

EPISODES = (50, 50, 50, 23)  # the last one open
CAPACITY = 150


def filled_replay(change: str) -> ReplayBuffer:
    """A wrapped replay of `generated_fnmdp` episodes under its `change` schedule."""
    env, spec = make_env("generated_fnmdp", pixels=False, seed=0, size="small", change=change)
    replay = ReplayBuffer.for_spec(spec, capacity=CAPACITY, theta_s_dim=2, theta_r_dim=2)
    rng = np.random.default_rng(0)
    for steps in EPISODES:
        obs, info = env.reset()
        for t in range(steps):
            action = rng.uniform(-1, 1, spec.action_dim).astype(np.float32)
            next_obs, reward, terminated, truncated, next_info = env.step(action)
            replay.add(obs, action, float(reward), is_first=t == 0, terminated=terminated,
                       truncated=truncated, theta_true=np.array(list(info["theta"].values())),
                       change_point=change_point(spec, t == 0, int(info["global_step"])),
                       theta_s=[t, 0], theta_r=[0, t])
            obs, info = next_obs, next_info
            if terminated or truncated:
                replay.add_final(obs, theta_true=np.array(list(info["theta"].values())),
                                 theta_s=[0, 0], theta_r=[0, 0])
                break
    env.close()
    return replay


def segment_of(replay: ReplayBuffer, slot: int) -> tuple[int, int]:
    """(first, last) logical slot of `slot`'s change segment, walked out by definition."""
    step, change = replay.stored("step"), replay.stored("change_point")
    starts = (step == 0) | change
    first = slot
    while first > 0 and not starts[first]:
        first -= 1
    last = slot
    while last + 1 < len(replay) and not starts[last + 1]:
        last += 1
    return first, last


def check_mate_arrays(replay: ReplayBuffer, batch: dict[str, np.ndarray]) -> np.ndarray:
    """Every mate array is the stored slot's (or the slot before's); returns the mates' logical
    positions `(B, K)`."""
    first_kept = replay.written - len(replay)
    mate = batch["mate_index"] - first_kept
    obs, action, reward = (replay.stored(key) for key in ("obs", "action", "reward"))
    step, is_last = replay.stored("step"), replay.stored("is_last")
    np.testing.assert_array_equal(batch["mate_obs"], obs[mate])
    np.testing.assert_array_equal(batch["mate_action"], action[mate])
    np.testing.assert_array_equal(batch["mate_reward"], reward[mate])
    np.testing.assert_array_equal(batch["mate_acted"], ~is_last[mate])
    has_prev = (mate > 0) & (step[mate] > 0)
    np.testing.assert_array_equal(batch["mate_has_prev"], has_prev)
    np.testing.assert_array_equal(batch["mate_prev_obs"][has_prev], obs[mate - 1][has_prev])
    np.testing.assert_array_equal(batch["mate_prev_action"][has_prev],
                                  action[mate - 1][has_prev])
    return mate


def anchors(replay: ReplayBuffer, batch: dict[str, np.ndarray], burn_in: int = 0) -> np.ndarray:
    """The logical slot of each mate's anchor step `(B, K)` (anchors count after the burn-in)."""
    window = batch["index"][:, burn_in:] - (replay.written - len(replay))
    return np.take_along_axis(window, batch["mate_anchor"], 1)


def test_mates_come_from_their_anchor_steps_segment_and_cover_the_window() -> None:
    replay = filled_replay("within_episode")
    batch = replay.sample_sequences(64, 10, np.random.default_rng(1), mates=40, burn_in=3)
    mate, anchor = check_mate_arrays(replay, batch), anchors(replay, batch, burn_in=3)
    assert batch["mate_anchor"].min() == 0 and batch["mate_anchor"].max() == 9  # after burn-in
    for row in range(len(mate)):
        for j in range(mate.shape[1]):
            first, last = segment_of(replay, int(anchor[row, j]))
            assert last - first <= 10  # within-episode segments are 10 steps (11 with o_H)
            assert first <= mate[row, j] <= last, (row, j)
    # a window over several segments draws mates from each, before and after the window too
    window = batch["index"][:, 3:] - (replay.written - len(replay))
    two = [row for row in range(len(window))
           if segment_of(replay, int(window[row, 0])) != segment_of(replay, int(window[row, -1]))]
    assert two
    for row in two:
        assert mate[row].min() < window[row, 0] or mate[row].max() > window[row, -1]
        mates_in = {segment_of(replay, int(slot)) for slot in mate[row]}
        assert mates_in == {segment_of(replay, int(slot)) for slot in window[row]}, row


def test_a_one_step_segment_draws_its_neighbours_in_the_same_episode() -> None:
    replay = filled_replay("continuous")
    batch = replay.sample_sequences(64, 10, np.random.default_rng(2), mates=12, mate_radius=3)
    mate, anchor = check_mate_arrays(replay, batch), anchors(replay, batch)
    step = replay.stored("step")
    offsets = mate - anchor
    assert np.abs(offsets).max() == 3 and (offsets != 0).any()
    np.testing.assert_array_equal(step[mate] - step[anchor], offsets)
    # without a radius the mates stay in the segment: the step itself (or, for an episode's
    # final observation, which no change point starts, the step before it too)
    alone = replay.sample_sequences(32, 10, np.random.default_rng(2), mates=4)
    mate, anchor = check_mate_arrays(replay, alone), anchors(replay, alone)
    assert (np.abs(mate - anchor) <= 1).all() and (mate <= anchor).all()


def test_the_segments_theta_is_trained_to_explain_its_mates() -> None:
    replay = filled_replay("within_episode")
    dims_spec = make_env("generated_fnmdp", pixels=False, seed=0, size="small",
                         change="within_episode")[1]
    torch.manual_seed(0)
    model = FNVAE(resolve_dims(dims_spec, FNVAEConfig.tiny()), FNVAEConfig.tiny())
    sample = replay.sample_sequences(8, 10, np.random.default_rng(3), mates=6)
    batch = to_model_batch(sample, torch.device("cpu"))
    model.fit_normalization(batch)
    model.eval()  # no running-mean updates between the calls compared
    out = fnvae_loss(model, batch)
    assert {"rec_rw_mates", "rec_dyn_mates"} <= set(out.terms)
    assert all(torch.isfinite(value) for value in out.terms.values())
    inference = model.change_factors.inference["r"]
    grads = torch.autograd.grad(out.terms["rec_rw_mates"], list(inference.parameters()),
                                allow_unused=True)
    assert any(g is not None and g.abs().sum() > 0 for g in grads)
    shifted = {**batch, "mate_reward": batch["mate_reward"] + 1.0}
    moved = fnvae_loss(model, shifted)
    assert moved.terms["rec_rw_mates"] != out.terms["rec_rw_mates"]
    for name in ("rec_rw", "rec_dyn", "kl_theta_r"):
        torch.testing.assert_close(moved.terms[name], out.terms[name])
    # each mate is decoded with its anchor's segment θ: another anchor, another term
    moved_anchor = {**batch, "mate_anchor": 9 - batch["mate_anchor"]}
    assert fnvae_loss(model, moved_anchor).terms["rec_rw_mates"] != out.terms["rec_rw_mates"]
    without = {key: value for key, value in batch.items() if not key.startswith("mate_")}
    assert "rec_rw_mates" not in fnvae_loss(model, without).terms


def test_pixel_replays_refuse_mates() -> None:
    env, spec = make_env("generated_fnmdp", pixels=True, image_size=16, frame_stack=2, seed=0)
    env.close()
    replay = ReplayBuffer.for_spec(spec, capacity=10)
    with pytest.raises(ValueError, match="symbolic observations only"):
        replay._segment_mates(np.zeros((1, 2), np.int64), 0, np.random.default_rng(0))
