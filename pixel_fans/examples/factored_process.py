"""A factored non-stationary process of one's own, as a plain gymnasium env: six states, two
actions, a dynamics factor θ^s on two states and a reward factor θ^r, with a known graph
(`true_graph()`, in graph.json's layout) that nothing in the trainer reads. Written apart from
`generated_fnmdp` (other mechanisms, other schedules), so that recovering its graph with
`python -m pixel_fans.train --env-module pixel_fans.examples.factored_process --task
gym:FactoredProcess-v0` and no other flag checks the trainer's defaults on a process no recipe
was tuned on (`python -m pixel_fans.bench.own_process` runs and scores that).

    s0' = 0.7 s0 + 0.5 a0                      s3' = 0.6 s3 + 0.4 tanh(s2 a1) + 0.3 a1
    s1' = 0.6 s1 + 0.5 tanh(s0) + 0.4 θ^s      s4' = 0.9 s4                 (a distractor)
    s2' = 0.8 s2 + 0.4 a1                      s5' = 0.5 s5 + 0.5 θ^s + 0.3 a0
    r   = −(s1 − θ^r)² − 0.5 s3² − 0.01 ‖a‖²

each state plus Gaussian noise of std 0.05 (the reward too); θ^s = 0.8 sin(0.4 i) and θ^r =
0.5 cos(0.25 i) in episode i, which starts from states uniform in [−0.5, 0.5].
"""
import gymnasium as gym
import numpy as np

NOISE_STD = 0.05
STATES, ACTIONS = 6, 2


class FactoredProcess(gym.Env):
    theta_r_names = ("theta_r",)  # acts on the reward; theta_s acts on the dynamics

    def __init__(self) -> None:
        self.episode = -1
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (STATES,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTIONS,), np.float32)

    @staticmethod
    def true_graph() -> dict[str, np.ndarray]:
        """The 0/1 masks, rows children and columns parents (graph.json's layout)."""
        s_to_s = np.zeros((STATES, STATES), int)
        for child, parents in {0: [0], 1: [1, 0], 2: [2], 3: [3, 2], 4: [4], 5: [5]}.items():
            s_to_s[child, parents] = 1
        a_to_s = np.zeros((STATES, ACTIONS), int)
        a_to_s[[0, 3, 2, 5], [0, 1, 1, 0]] = 1
        theta_s_to_s = np.zeros((STATES, 1), int)
        theta_s_to_s[[1, 5], 0] = 1
        s_to_r = np.zeros((1, STATES), int)
        s_to_r[0, [1, 3]] = 1
        return {"s->s": s_to_s, "a->s": a_to_s, "theta_s->s": theta_s_to_s, "s->r": s_to_r,
                "a->r": np.ones((1, ACTIONS), int)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode = 0 if seed is not None else self.episode + 1  # a seed restarts the process
        self.theta = {"theta_s": 0.8 * np.sin(0.4 * self.episode),
                      "theta_r": 0.5 * np.cos(0.25 * self.episode)}
        self.s = self.np_random.uniform(-0.5, 0.5, STATES)
        return self.s.astype(np.float32), {"theta": dict(self.theta)}

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
        s, theta_s = self.s, self.theta["theta_s"]
        reward = (-(s[1] - self.theta["theta_r"]) ** 2 - 0.5 * s[3] ** 2 - 0.01 * (a @ a)
                  + NOISE_STD * self.np_random.standard_normal())
        mean = np.array([
            0.7 * s[0] + 0.5 * a[0],
            0.6 * s[1] + 0.5 * np.tanh(s[0]) + 0.4 * theta_s,
            0.8 * s[2] + 0.4 * a[1],
            0.6 * s[3] + 0.4 * np.tanh(s[2] * a[1]) + 0.3 * a[1],
            0.9 * s[4],
            0.5 * s[5] + 0.5 * theta_s + 0.3 * a[0],
        ])
        self.s = mean + NOISE_STD * self.np_random.standard_normal(STATES)
        return self.s.astype(np.float32), float(reward), False, False, {"theta": dict(self.theta)}


if "FactoredProcess-v0" not in gym.registry:
    gym.register("FactoredProcess-v0", entry_point=f"{__name__}:FactoredProcess",
                 max_episode_steps=50)
