"""The replay buffer against real envs: stacks rebuilt from single frames equal the env's own.

The pixel env is the Half-Cheetah task (16 px, 3 stacked frames); a small capacity makes the
buffer wrap, drop the start of an episode, hold an abandoned episode and an open one at the head.
CartPole (symbolic, with a short time limit) supplies both real terminations and truncations.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import pytest
import torch

from pixel_fans.agent.replay import ReplayBuffer
from pixel_fans.envs import make_env

K, SIZE, CAPACITY = 3, 16, 80


@dataclass
class Record:
    """What the env really returned, per slot in write order (the buffer's `index`)."""

    obs: list[np.ndarray] = field(default_factory=list)
    episode: list[int] = field(default_factory=list)
    step: list[int] = field(default_factory=list)
    is_last: list[bool] = field(default_factory=list)
    terminated: list[bool] = field(default_factory=list)
    action: list[np.ndarray] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    theta_s: list[np.ndarray] = field(default_factory=list)


def run_episode(env: gym.Env, buffer: ReplayBuffer, record: Record, episode: int, steps: int,
                rng: np.random.Generator, with_theta: bool = True) -> None:
    """Run up to `steps` steps as the trainer does; an episode cut short is left open."""
    obs, info = env.reset()
    for t in range(steps):
        action = rng.uniform(-1.0, 1.0, buffer.action_dim).astype(np.float32)
        env_action = action if with_theta else int(action[0] > 0)
        next_obs, reward, terminated, truncated, next_info = env.step(env_action)
        theta = np.array(list(info["theta"].values()), np.float32) if with_theta else None
        theta_s = rng.normal(size=2).astype(np.float32) if with_theta else None
        buffer.add(obs, action, float(reward), is_first=t == 0, terminated=terminated,
                   truncated=truncated, theta_true=theta, change_point=t == 0, theta_s=theta_s)
        record.obs.append(obs)
        record.episode.append(episode)
        record.step.append(t)
        record.is_last.append(False)
        record.terminated.append(terminated)
        record.action.append(action)
        record.theta.append(theta if theta is not None else np.zeros(0, np.float32))
        record.theta_s.append(theta_s if theta_s is not None else np.zeros(0, np.float32))
        obs, info = next_obs, next_info
        if terminated or truncated:
            final_theta = np.array(list(info["theta"].values()), np.float32) if with_theta else None
            final_theta_s = rng.normal(size=2).astype(np.float32) if with_theta else None
            buffer.add_final(obs, theta_true=final_theta, theta_s=final_theta_s)
            record.obs.append(obs)
            record.episode.append(episode)
            record.step.append(t + 1)
            record.is_last.append(True)
            record.terminated.append(False)
            record.action.append(np.zeros_like(action))
            record.theta.append(final_theta if final_theta is not None else np.zeros(0))
            record.theta_s.append(final_theta_s if final_theta_s is not None else np.zeros(0))
            return


@pytest.fixture(scope="module")
def cheetah_buffer() -> tuple[ReplayBuffer, Record]:
    """Two full 50-step episodes, one abandoned after 12 steps, one open after 20 (134 slots)."""
    env, spec = make_env("half_cheetah_wind_aep", pixels=True, image_size=SIZE, frame_stack=K,
                         seed=0)
    buffer = ReplayBuffer.for_spec(spec, capacity=CAPACITY, theta_s_dim=2)
    record, rng = Record(), np.random.default_rng(0)
    for episode, steps in enumerate((50, 50, 12, 20)):
        run_episode(env, buffer, record, episode, steps, rng)
    env.close()
    assert buffer.written == len(record.obs) == 134 and len(buffer) == CAPACITY
    return buffer, record


def kept(buffer: ReplayBuffer) -> range:
    return range(buffer.written - len(buffer), buffer.written)


def expected_starts(buffer: ReplayBuffer, record: Record) -> set[int]:
    """Transition starts by definition: next slot kept, same episode, stack frames kept."""
    ids = kept(buffer)
    return {i for i in ids if i + 1 in ids and not record.is_last[i]
            and record.episode[i + 1] == record.episode[i]
            and i - min(record.step[i], K - 1) >= ids.start}


def test_transitions_rebuild_the_envs_stacks_across_boundaries_and_wrap(cheetah_buffer) -> None:
    buffer, record = cheetah_buffer
    batch = buffer.sample_transitions(3000, np.random.default_rng(1))
    assert batch["obs"].shape == batch["next_obs"].shape == (3000, K, SIZE, SIZE, 3)
    assert batch["obs"].dtype == np.uint8
    starts = expected_starts(buffer, record)
    assert set(batch["index"].tolist()) == starts  # every valid start drawn, nothing else
    # The kept window holds episode 1's end (its start overwritten), episode 2 (abandoned after
    # 12 steps, so its last step has no next observation) and episode 3, open at the head.
    assert {record.episode[i] for i in starts} == {1, 2, 3}
    assert 113 not in starts and 133 not in starts and 54 not in starts and 56 in starts
    for b, i in enumerate(batch["index"]):
        np.testing.assert_array_equal(batch["obs"][b], record.obs[i])
        np.testing.assert_array_equal(batch["next_obs"][b], record.obs[i + 1])
        np.testing.assert_array_equal(batch["action"][b], record.action[i])
        np.testing.assert_array_equal(batch["theta_true"][b], record.theta[i])
        np.testing.assert_array_equal(batch["theta_s"][b], record.theta_s[i])
        np.testing.assert_array_equal(batch["next_theta_s"][b], record.theta_s[i + 1])
    # Stacks that start an episode repeat its first frame (the env's own reset stack).
    first = [b for b, i in enumerate(batch["index"]) if record.step[i] == 0]
    assert first and all((batch["obs"][b] == batch["obs"][b][:1]).all() for b in first)


def test_stored_arrays_come_oldest_first_across_the_wrap(cheetah_buffer) -> None:
    buffer, record = cheetah_buffer
    oldest = kept(buffer).start
    np.testing.assert_array_equal(buffer.stored("theta_s"), np.stack(record.theta_s[oldest:]))
    np.testing.assert_array_equal(buffer.stored("theta_true"), np.stack(record.theta[oldest:]))
    with pytest.raises(ValueError, match="stores no 'theta_r'"):
        buffer.stored("theta_r")


def test_overwrite_replaces_an_array_oldest_first_and_observation_rebuilds_stacks(
        cheetah_buffer) -> None:
    buffer, record = cheetah_buffer
    copy = _round_trip(buffer)  # the module's buffer stays as recorded
    oldest = kept(copy).start
    values = np.arange(2 * len(copy), dtype=np.float32).reshape(-1, 2)
    copy.overwrite("theta_s", values)
    np.testing.assert_array_equal(copy.stored("theta_s"), values)
    batch = copy.sample_sequences(50, 5, np.random.default_rng(3))
    np.testing.assert_array_equal(batch["theta_s"], values[batch["index"] - oldest])
    with pytest.raises(ValueError, match="expected"):
        copy.overwrite("theta_s", values[1:])
    with pytest.raises(ValueError, match="not an overwritable"):
        copy.overwrite("obs", copy.stored("obs"))
    for logical in (0, 1, 60, len(copy) - 1):
        if logical >= min(record.step[oldest + logical], K - 1):  # its stack is still kept
            np.testing.assert_array_equal(copy.observation(logical),
                                          record.obs[oldest + logical])


def test_sequences_stay_behind_the_write_head_and_match_the_env(cheetah_buffer) -> None:
    buffer, record = cheetah_buffer
    batch = buffer.sample_sequences(400, 10, np.random.default_rng(2))
    assert batch["obs"].shape == (400, 10, K, SIZE, SIZE, 3)
    assert batch["action"].shape == (400, 10, 6) and batch["theta_true"].shape == (400, 10, 1)
    index = batch["index"]
    assert (np.diff(index, axis=1) == 1).all()
    assert index.min() >= kept(buffer).start and index.max() < buffer.written
    assert index[:, -1].max() == buffer.written - 1  # the newest slot is reachable
    assert batch["is_first"].any() and batch["is_last"].any()  # windows cross episodes
    for b in range(0, 400, 7):
        for t, i in enumerate(index[b]):
            np.testing.assert_array_equal(batch["obs"][b, t], record.obs[i])
            assert batch["is_first"][b, t] == (record.step[i] == 0)
            assert batch["is_last"][b, t] == record.is_last[i]
            assert batch["change_point"][b, t] == (record.step[i] == 0 and not record.is_last[i])
            np.testing.assert_array_equal(batch["action"][b, t], record.action[i])


def test_terminated_and_truncated_are_kept_apart_on_cartpole() -> None:
    env = gym.make("CartPole-v1", max_episode_steps=12)
    env.reset(seed=0)
    buffer = ReplayBuffer((4,), 1, 0, capacity=1000)
    record, rng = Record(), np.random.default_rng(3)
    for episode in range(60):
        run_episode(env, buffer, record, episode, 100, rng, with_theta=False)
    ends = [i for i, last in enumerate(record.is_last) if last]
    terminated = [i - 1 for i in ends if record.terminated[i - 1]]
    truncated = [i - 1 for i in ends if not record.terminated[i - 1]]
    assert terminated and truncated  # the time limit cut some episodes, the pole ended others
    batch = buffer.sample_transitions(4000, np.random.default_rng(4))
    assert batch["terminated"].dtype == np.float32
    for b, i in enumerate(batch["index"]):
        assert batch["terminated"][b] == float(record.terminated[i])
        np.testing.assert_array_equal(batch["next_obs"][b], record.obs[i + 1])
    drawn = set(batch["index"].tolist())
    assert set(terminated) <= drawn and set(truncated) <= drawn
    assert batch["theta_true"].shape == (4000, 0) and "theta_s" not in batch


def _round_trip(buffer: ReplayBuffer) -> ReplayBuffer:
    data = io.BytesIO()
    torch.save(buffer.state_dict(), data)
    data.seek(0)
    restored = ReplayBuffer(buffer.obs_shape, buffer.action_dim, 1, capacity=buffer.capacity,
                            theta_s_dim=2)
    restored.load_state_dict(torch.load(data, weights_only=True))
    return restored


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_state_dict_round_trip_gives_identical_samples(cheetah_buffer) -> None:
    buffer, _ = cheetah_buffer
    restored = _round_trip(buffer)
    assert restored.nbytes == buffer.nbytes and restored.written == buffer.written
    _same(buffer.sample_transitions(64, np.random.default_rng(5)),
          restored.sample_transitions(64, np.random.default_rng(5)))
    _same(buffer.sample_sequences(8, 10, np.random.default_rng(6)),
          restored.sample_sequences(8, 10, np.random.default_rng(6)))


def test_partly_filled_round_trip_continues_the_open_episode() -> None:
    env, spec = make_env("half_cheetah_wind_aep", pixels=True, image_size=SIZE, frame_stack=K,
                         seed=1)
    buffer = ReplayBuffer.for_spec(spec, capacity=CAPACITY, theta_s_dim=2)
    rng = np.random.default_rng(7)
    run_episode(env, buffer, Record(), 0, 9, rng)
    restored = _round_trip(buffer)
    obs = env.step(np.zeros(6))[0]
    for target in (buffer, restored):
        target.add(obs, np.zeros(6), 0.0, is_first=False, terminated=False, truncated=False,
                   theta_true=np.zeros(1), theta_s=np.zeros(2))
    env.close()
    _same(buffer.sample_transitions(32, np.random.default_rng(8)),
          restored.sample_transitions(32, np.random.default_rng(8)))
    assert len(restored) == 10 and restored.transition_starts().tolist() == list(range(9))


def test_frames_are_stored_once() -> None:
    buffer = ReplayBuffer((4, 64, 64, 3), 4, 2, capacity=1000)
    per_slot = 64 * 64 * 3 + 4 * 4 + 4 + 1 + 1 + 4 + 1 + 4 * 2  # frame, action, flags, step, θ
    assert buffer.nbytes == 1000 * per_slot


def test_misuse_is_refused_with_the_fix() -> None:
    buffer = ReplayBuffer((3,), 1, 0, capacity=10)
    with pytest.raises(ValueError, match="is_first=True"):
        buffer.add(np.zeros(3), np.zeros(1), 0.0, is_first=False, terminated=False,
                   truncated=False)
    with pytest.raises(ValueError, match="follows an add"):
        buffer.add_final(np.zeros(3))
    buffer.add(np.zeros(3), np.zeros(1), 0.0, is_first=True, terminated=False, truncated=True)
    with pytest.raises(ValueError, match="add_final"):
        buffer.add(np.zeros(3), np.zeros(1), 0.0, is_first=True, terminated=False,
                   truncated=False)
    with pytest.raises(ValueError, match="no complete transition"):
        buffer.sample_transitions(4, np.random.default_rng(0))
