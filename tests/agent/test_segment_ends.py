"""`ReplayBuffer.segment_ends`: the last slot of each slot's change segment (where segment mates
are drawn from).

The replay is filled from the real Half-Cheetah wind env, with a change point inside each episode
as a within-episode schedule flags it; a small capacity makes it wrap and keep an open episode.
"""

import numpy as np

from pixel_fans.agent import ReplayBuffer
from pixel_fans.envs import make_env

SYMBOLIC = "half_cheetah_wind_aep"
CHANGE_AT = 20  # the within-episode change point of every episode


def filled_replay() -> ReplayBuffer:
    """Episodes of 50, 50 and 30 (open) steps in 100 slots."""
    env, spec = make_env(SYMBOLIC, pixels=False, seed=0)
    replay = ReplayBuffer.for_spec(spec, capacity=100, theta_s_dim=1, theta_r_dim=1)
    rng = np.random.default_rng(0)
    for steps in (50, 50, 30):
        obs, info = env.reset()
        for t in range(steps):
            action = rng.uniform(-1, 1, spec.action_dim).astype(np.float32)
            next_obs, reward, terminated, truncated, next_info = env.step(action)
            truncated = truncated or t == 49
            replay.add(obs, action, float(reward), is_first=t == 0, terminated=terminated,
                       truncated=truncated, theta_true=np.array([info["theta"]["wind"]]),
                       change_point=t in (0, CHANGE_AT), theta_s=[0.0], theta_r=[0.0])
            obs, info = next_obs, next_info
            if terminated or truncated:
                replay.add_final(obs, theta_true=np.array([info["theta"]["wind"]]),
                                 theta_s=[0.0], theta_r=[0.0])
                break
    env.close()
    return replay


def test_each_slots_segment_ends_at_the_next_change_point_or_the_newest_slot() -> None:
    replay = filled_replay()
    step, written = replay.stored("step"), replay.written
    first_kept = written - len(replay)
    ends = replay.segment_ends()
    for slot in range(len(replay)):
        end = slot  # by definition: walk on while the next kept slot continues the segment
        while end + 1 < len(replay) and step[end + 1] not in (0, CHANGE_AT):
            end += 1
        assert ends[slot] == end, slot
    # the oldest kept slot, 32, is in the first episode's second segment; the third is open
    assert first_kept == 132 - 100 and ends[0] == 50 - first_kept
    assert ends[-1] == len(replay) - 1  # the open segment ends at the newest slot for now
