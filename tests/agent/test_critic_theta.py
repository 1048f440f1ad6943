"""`--critic-theta held`: the replay's segment-held θ and SAC's asymmetric critic inputs.

The replay is filled from the real Half-Cheetah wind env, with a change point inside each episode
as a within-episode schedule flags it; a small capacity makes it wrap and keep an open episode.
"""

from pathlib import Path

import numpy as np
import torch
from run_helpers import debug_config, metrics

from pixel_fans.agent import SAC, ReplayBuffer, SACBatch, SACConfig
from pixel_fans.bench.theta_use import theta_use
from pixel_fans.envs import make_env
from pixel_fans.run.cli import parse_config
from pixel_fans.run.config import preset_config, with_values
from pixel_fans.run.loop import restore_trainer
from pixel_fans.train import run

SYMBOLIC = "half_cheetah_wind_aep"
CHANGE_AT = 20  # the within-episode change point of every episode


def filled_replay() -> ReplayBuffer:
    """Episodes of 50, 50 and 30 (open) steps in 100 slots; θ^s of slot i is i."""
    env, spec = make_env(SYMBOLIC, pixels=False, seed=0)
    replay = ReplayBuffer.for_spec(spec, capacity=100, theta_s_dim=1, theta_r_dim=1)
    rng, slot = np.random.default_rng(0), 0
    for steps in (50, 50, 30):
        obs, info = env.reset()
        for t in range(steps):
            action = rng.uniform(-1, 1, spec.action_dim).astype(np.float32)
            next_obs, reward, terminated, truncated, next_info = env.step(action)
            truncated = truncated or t == 49
            replay.add(obs, action, float(reward), is_first=t == 0, terminated=terminated,
                       truncated=truncated, theta_true=np.array([info["theta"]["wind"]]),
                       change_point=t in (0, CHANGE_AT), theta_s=[slot], theta_r=[-slot])
            slot += 1
            obs, info = next_obs, next_info
            if terminated or truncated:
                replay.add_final(obs, theta_true=np.array([info["theta"]["wind"]]),
                                 theta_s=[slot], theta_r=[-slot])
                slot += 1
                break
    env.close()
    return replay


def test_each_slot_holds_the_theta_of_its_segments_last_slot() -> None:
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
    batch = replay.sample_transitions(64, np.random.default_rng(1), held=True)
    np.testing.assert_array_equal(batch["held_theta_s"][:, 0],
                                  first_kept + ends[batch["index"] - first_kept])
    np.testing.assert_array_equal(batch["held_theta_r"], -batch["held_theta_s"])
    np.testing.assert_array_equal(batch["next_held_theta_s"][:, 0],
                                  first_kept + ends[batch["index"] + 1 - first_kept])
    assert "held_theta_s" not in replay.sample_transitions(4, np.random.default_rng(1))


def test_sacs_critics_learn_from_what_only_their_inputs_hold() -> None:
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    hidden = rng.normal(size=(256, 1)).astype(np.float32)  # decides the reward; the actor is blind
    blind = np.zeros((256, 2), np.float32)
    told = np.concatenate([hidden, np.zeros_like(hidden)], axis=1)
    action = rng.uniform(-1, 1, (256, 1)).astype(np.float32)
    done = np.ones(256, np.float32)  # no bootstrap: Q's target is the reward

    def trained(critic_inputs: np.ndarray | None) -> SAC:
        sac = SAC(2, 1, SACConfig(hidden_dim=32), "cpu", seed=0)
        for _ in range(300):
            sac.update(SACBatch(blind, action, hidden[:, 0], blind, done, critic_inputs, blind))
        return sac

    def q(sac: SAC) -> np.ndarray:
        with torch.no_grad():
            return torch.min(*sac.critic(torch.as_tensor(told), torch.as_tensor(action))).numpy()

    asymmetric = trained(told)
    assert np.corrcoef(q(asymmetric), hidden[:, 0])[0, 1] > 0.9
    symmetric, default = trained(blind), trained(None)  # critic_inputs None: the actor's inputs
    assert q(symmetric).std() < 0.1 * q(asymmetric).std()
    for a, b in zip(symmetric.critic.parameters(), default.critic.parameters(), strict=True):
        assert torch.equal(a, b)


def test_held_critic_runs_resume_exactly_train_on_other_theta_and_are_measured_so(
        tmp_path: Path) -> None:
    held = dict(task=SYMBOLIC, pixels=False, critic_theta="held")
    run(debug_config(tmp_path, "straight", **held))
    run(debug_config(tmp_path, "halves", **held), stop_after=50)
    run(with_values(preset_config("debug"), {"resume": str(tmp_path / "halves")}))
    assert metrics(tmp_path / "halves") == metrics(tmp_path / "straight")
    run(debug_config(tmp_path, "acting", task=SYMBOLIC, pixels=False))
    assert metrics(tmp_path / "acting") != metrics(tmp_path / "straight")
    assert parse_config([]).policy.critic_theta == "acting"
    assert parse_config(["--critic-theta", "held"]).policy.critic_theta == "held"

    # bench.theta_use gives a held run's critic the held θ it trained on
    result = theta_use(tmp_path / "straight", samples=256, seed=0)
    trainer, _ = restore_trainer(tmp_path / "straight", "cpu")
    try:
        batch = trainer.replay.sample_transitions(256, np.random.default_rng(0), held=True)
        held_inputs = trainer.agent.inputs(batch["obs"], batch["held_theta_s"],
                                           batch["held_theta_r"], batch["theta_true"])
        with torch.no_grad():
            q = torch.min(*trainer.agent.sac.critic(torch.as_tensor(held_inputs),
                                              torch.as_tensor(batch["action"])))
    finally:
        trainer.close()
    assert result.q_std == float(q.std())
