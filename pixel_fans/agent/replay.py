"""Replay buffer that stores each env step once; stacked pixel observations are rebuilt on sampling.

Layout: one slot per observation, in write order, circular over `capacity` slots. Slot t holds
Alg. A2's (s_t, a_t, r_t, θ^s_t, θ^r_t) (line 21): the observation o_t, the action taken at it,
the reward that action got, whether that step terminated, and the factors in force at o_t (the
true θ and, if stored, the inferred θ^s / θ^r the agent acted on). An episode of H steps takes
H + 1 slots: after the step that ends it (terminated or truncated) `add_final` stores o_H, whose
action and reward are zero padding (`is_last`). Each slot also keeps `step`, its index within
its episode (`is_first` is `step == 0`).

Pixels: a slot keeps ONE uint8 frame (H, W, 3), the newest of the env's stack. The stack
(k, H, W, 3) of slot p is rebuilt from the frames of slots p - min(j, step_p), j = k-1..0: the
k most recent frames of the episode, the first frame repeated before its start (as the env fills
its stack at reset). A slot whose stack would reach behind the oldest slot kept (its episode's
start was overwritten) is never sampled as an observation.

Transitions (o_t, a_t, r_t, o_{t+1}) start at slot p only when slot p+1 is in the buffer (p is not
the newest slot: never across the write head) and continues p's episode (step_{p+1} = step_p + 1).
So neither an episode's final observation nor the last slot of an episode abandoned before its end
(a resumed run restarts its env) starts one. `terminated` is 1 only for a real termination.

Positions are "logical" (0 = oldest slot kept, size-1 = newest) inside; arrays are physical.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from pixel_fans.envs.spec import EnvSpec

DEFAULT_CAPACITY = 50_000
STATE_VERSION = 1
_NO_EPISODE = -1


class ReplayBuffer:
    """Circular replay of env steps (see the module docstring).

    obs_shape: the env's observation shape, `(k, H, W, 3)` uint8 pixels or `(d,)` symbolic.
    theta_dim: width of the true factor vector (0 for tasks without known θ).
    theta_s_dim / theta_r_dim: width of the inferred θ^s / θ^r to store, None to store none.
    latent_dim: width of the inferred latent state s_t to store (pixel FANS: the policy's state
    input, computed once when acting), None to store none.
    capacity: slots (observations); an H-step episode uses H + 1.
    """

    def __init__(
        self,
        obs_shape: tuple[int, ...],
        action_dim: int,
        theta_dim: int,
        *,
        capacity: int = DEFAULT_CAPACITY,
        theta_s_dim: int | None = None,
        theta_r_dim: int | None = None,
        latent_dim: int | None = None,
    ) -> None:
        if len(obs_shape) not in (1, 4) or (len(obs_shape) == 4 and obs_shape[-1] != 3):
            raise ValueError(f"obs_shape must be (k, H, W, 3) or (d,), got {obs_shape}")
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.obs_shape = tuple(int(n) for n in obs_shape)
        self.pixels = len(obs_shape) == 4
        self.frame_stack = self.obs_shape[0] if self.pixels else 1
        self.capacity = capacity
        self.action_dim = action_dim
        self.theta_dim, self.theta_s_dim, self.theta_r_dim = theta_dim, theta_s_dim, theta_r_dim
        slot_shape = self.obs_shape[1:] if self.pixels else self.obs_shape
        self._arrays: dict[str, np.ndarray] = {
            "obs": np.zeros((capacity, *slot_shape), np.uint8 if self.pixels else np.float32),
            "action": np.zeros((capacity, action_dim), np.float32),
            "reward": np.zeros(capacity, np.float32),
            "terminated": np.zeros(capacity, np.bool_),
            "is_last": np.zeros(capacity, np.bool_),
            "step": np.zeros(capacity, np.int32),
            "change_point": np.zeros(capacity, np.bool_),
            "theta_true": np.zeros((capacity, theta_dim), np.float32),
        }
        self._thetas = ["theta_true"]
        for key, dim in (("theta_s", theta_s_dim), ("theta_r", theta_r_dim),
                         ("latent_state", latent_dim)):
            if dim is not None:
                self._arrays[key] = np.zeros((capacity, dim), np.float32)
                self._thetas.append(key)
        self._head = 0  # next physical slot written
        self._size = 0
        self._written = 0  # slots written since construction (not reduced by overwrites)
        self._next_step = _NO_EPISODE  # episode step of the next `add`, -1 with no open episode
        self._await_final = False  # the last `add` ended its episode: `add_final` comes next

    @classmethod
    def for_spec(
        cls,
        spec: EnvSpec,
        *,
        capacity: int = DEFAULT_CAPACITY,
        theta_s_dim: int | None = None,
        theta_r_dim: int | None = None,
        latent_dim: int | None = None,
    ) -> ReplayBuffer:
        """A buffer for the observations, actions and true factors of `spec`."""
        return cls(spec.obs_shape, spec.action_dim, len(spec.theta_names), capacity=capacity,
                   theta_s_dim=theta_s_dim, theta_r_dim=theta_r_dim, latent_dim=latent_dim)

    # --- writing ---------------------------------------------------------------------------

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        *,
        is_first: bool,
        terminated: bool,
        truncated: bool,
        theta_true: np.ndarray | None = None,
        change_point: bool = False,
        theta_s: np.ndarray | None = None,
        theta_r: np.ndarray | None = None,
        latent_state: np.ndarray | None = None,
    ) -> None:
        """Store step t: o_t (the env's observation, stacked or one frame), a_t, r_t, its flags.

        is_first: o_t is the observation returned by `reset()`. Starting an episode while one is
        open abandons the open one (its last step then starts no transition).
        terminated / truncated: what `env.step(a_t)` returned; after either, `add_final` must
        store o_{t+1} before the next `add`.
        theta_true / theta_s / theta_r: the factors at o_t (true; inferred ones the agent used).
        change_point: θ (re)starts at this observation (the trainer's change-point flag).
        """
        if self._await_final:
            raise ValueError("the previous step ended its episode: add_final(next_obs) comes first")
        if not is_first and self._next_step == _NO_EPISODE:
            raise ValueError("no episode is open: an episode's first add() needs is_first=True")
        step = 0 if is_first else self._next_step
        action = np.asarray(action, np.float32)
        if action.shape != (self.action_dim,):
            raise ValueError(f"action has shape {action.shape}, expected ({self.action_dim},)")
        factors = {"theta_true": theta_true, "theta_s": theta_s, "theta_r": theta_r,
                   "latent_state": latent_state}
        self._write(obs, step, change_point, factors, action, float(reward), bool(terminated))
        self._next_step = step + 1
        self._await_final = bool(terminated or truncated)

    def add_final(
        self,
        obs: np.ndarray,
        *,
        theta_true: np.ndarray | None = None,
        change_point: bool = False,
        theta_s: np.ndarray | None = None,
        theta_r: np.ndarray | None = None,
        latent_state: np.ndarray | None = None,
    ) -> None:
        """Store an episode's last observation o_H, returned by the step that ended it."""
        if not self._await_final:
            raise ValueError("add_final() follows an add() with terminated or truncated True")
        factors = {"theta_true": theta_true, "theta_s": theta_s, "theta_r": theta_r,
                   "latent_state": latent_state}
        self._write(obs, self._next_step, change_point, factors, None, 0.0, False)
        self._next_step = _NO_EPISODE
        self._await_final = False

    def _write(self, obs: np.ndarray, step: int, change_point: bool,
               factors: dict[str, np.ndarray | None], action: np.ndarray | None, reward: float,
               terminated: bool) -> None:
        """Fill the slot at the head (action None: an episode's final observation) and advance."""
        arrays, slot = self._arrays, self._head
        arrays["obs"][slot] = self._frame(obs)
        for key, value in factors.items():
            if key not in arrays:
                if value is not None:
                    raise ValueError(f"{key} given, but the buffer was built without {key}_dim")
                continue
            width = arrays[key].shape[1]
            if value is None and width > 0:
                raise ValueError(f"{key} (width {width}) is required by this buffer")
            vector = np.zeros(0, np.float32) if value is None else np.asarray(value, np.float32)
            if vector.shape != (width,):
                raise ValueError(f"{key} has shape {vector.shape}, expected ({width},)")
            arrays[key][slot] = vector
        arrays["action"][slot] = 0.0 if action is None else action
        arrays["reward"][slot] = reward
        arrays["terminated"][slot] = terminated
        arrays["is_last"][slot] = action is None
        arrays["step"][slot] = step
        arrays["change_point"][slot] = change_point
        self._head = (slot + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)
        self._written += 1

    def _frame(self, obs: np.ndarray) -> np.ndarray:
        """The part of `obs` a slot keeps: the newest frame of a stack, or the state vector."""
        obs = np.asarray(obs)
        if not self.pixels:
            if obs.shape != self.obs_shape:
                raise ValueError(f"obs has shape {obs.shape}, expected {self.obs_shape}")
            return obs
        if obs.shape not in (self.obs_shape, self.obs_shape[1:]) or obs.dtype != np.uint8:
            raise ValueError(f"pixel obs must be uint8 {self.obs_shape} or {self.obs_shape[1:]}, "
                             f"got {obs.dtype} {obs.shape}")
        return obs[-1] if obs.ndim == 4 else obs

    # --- sampling --------------------------------------------------------------------------

    def _physical(self, logical: np.ndarray) -> np.ndarray:
        return (self._head - self._size + logical) % self.capacity

    def _stack_ok(self, logical: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Whether the frames of each slot's stack are all still in the buffer."""
        return logical >= np.minimum(step, self.frame_stack - 1)

    def _stacked(self, logical: np.ndarray, extra: int = 0) -> np.ndarray:
        """Observations of slots `logical` (any shape S): `(*S, k + extra, H, W, 3)` or `(*S, d)`.

        With `extra` > 0 the window starts `extra` frames earlier, in the same episode: slot p's
        window with extra = 1 holds the stacks of p - 1 and p, as `[..., :k]` and `[..., 1:]`.
        """
        physical = self._physical(logical)
        frames = self._arrays["obs"]
        if not self.pixels:
            return frames[physical]
        back = np.arange(self.frame_stack - 1 + extra, -1, -1)
        offsets = np.minimum(back, self._arrays["step"][physical][..., None])
        return frames[self._physical(logical[..., None] - offsets)]

    def transition_starts(self) -> np.ndarray:
        """Logical positions of the slots that start a sampleable transition, ascending."""
        if self._size < 2:
            return np.zeros(0, np.int64)
        logical = np.arange(self._size)
        physical = self._physical(logical)
        step = self._arrays["step"][physical]
        ok = (step[1:] == step[:-1] + 1) & ~self._arrays["is_last"][physical[:-1]]
        ok &= self._stack_ok(logical[:-1], step[:-1])
        return np.flatnonzero(ok)

    def _starts_segment(self) -> np.ndarray:
        """`(len(self),)` bool: the kept slot starts a change segment (a change point, an episode
        start, or the oldest slot kept)."""
        physical = self._physical(np.arange(self._size))
        starts = self._arrays["change_point"][physical] | (self._arrays["step"][physical] == 0)
        if self._size:
            starts[0] = True
        return starts

    def _segment_starts(self) -> np.ndarray:
        """`(len(self),)` logical position of the first kept slot of each slot's change segment."""
        starts = self._starts_segment()
        return np.maximum.accumulate(np.where(starts, np.arange(self._size), 0))

    def _theta_chain(self, before: np.ndarray) -> dict[str, np.ndarray]:
        """The θ chain an acting FN-VAE carried after observing slots `before` `(B,)` (logical,
        -1 for none): its θ there (`chain_theta_*`, the stored inferred θ of that slot) and the
        previous segment's θ (`chain_theta_*_prev`, stored at the slot before its segment began),
        with `chain_has_theta` / `chain_has_prev` `(B,)` saying whether those slots are kept."""
        has = before >= 0
        prev = np.where(has, self._segment_starts()[np.maximum(before, 0)] - 1, -1)
        has_prev = prev >= 0
        chain = {"chain_has_theta": has, "chain_has_prev": has_prev}
        for key in ("theta_s", "theta_r"):
            values = self._arrays[key]
            chain[f"chain_{key}"] = np.where(
                has[:, None], values[self._physical(np.maximum(before, 0))], 0.0)
            chain[f"chain_{key}_prev"] = np.where(
                has_prev[:, None], values[self._physical(np.maximum(prev, 0))], 0.0)
        return chain

    def segment_ends(self) -> np.ndarray:
        """`(len(self),)` logical position of the last kept slot of each slot's change segment.

        A segment starts at a slot flagged `change_point` or at an episode start and runs up to
        the next one; a segment still being written (the newest) ends at the newest slot for now.
        Slots before the first start kept belong to the segment they continue.
        """
        starts = self._starts_segment()
        last = np.flatnonzero(np.append(starts[1:], True))
        return last[np.cumsum(starts) - 1]

    def sample_transitions(
        self, batch_size: int, rng: np.random.Generator
    ) -> dict[str, np.ndarray]:
        """`batch_size` transitions drawn uniformly (with replacement) from the complete ones.

        Returns obs / next_obs `(B, k, H, W, 3)` uint8 or `(B, d)` float32 (with pixels, views of
        one `(B, k+1, H, W, 3)` gather), action `(B, m)`, reward `(B,)`, terminated `(B,)` float32
        (1 only for a true termination, for bootstrapping), theta_true / next_theta_true `(B, n)`
        and, when stored, theta_s / next_theta_s and theta_r / next_theta_r; index `(B,)` int64,
        the o_t slot's number in write order (0 = the first slot ever written), for logs and tests.
        """
        starts = self.transition_starts()
        if starts.size == 0:
            raise ValueError(f"no complete transition among {self._size} slots; add more steps")
        logical = starts[rng.integers(0, starts.size, size=batch_size)]
        now, nxt = self._physical(logical), self._physical(logical + 1)
        arrays = self._arrays
        if self.pixels:
            window = self._stacked(logical + 1, extra=1)
            obs, next_obs = window[:, :-1], window[:, 1:]
        else:
            obs, next_obs = arrays["obs"][now], arrays["obs"][nxt]
        batch = {
            "obs": obs,
            "action": arrays["action"][now],
            "reward": arrays["reward"][now],
            "next_obs": next_obs,
            "terminated": arrays["terminated"][now].astype(np.float32),
            "index": self._written - self._size + logical,
        }
        for key in self._thetas:
            batch[key], batch[f"next_{key}"] = arrays[key][now], arrays[key][nxt]
        return batch

    def sample_sequences(
        self, batch_size: int, length: int, rng: np.random.Generator, burn_in: int = 0,
        mates: int = 0, mate_radius: int = 0,
    ) -> dict[str, np.ndarray]:
        """`batch_size` windows of `burn_in + length` consecutive slots, never across the write
        head.

        Windows may cross episodes; `is_first` marks where one starts (reset carries there).
        Returns obs `(B, T, k, H, W, 3)` uint8 or `(B, T, d)`, action `(B, T, m)`, reward
        `(B, T)`, is_first / is_last / terminated / change_point `(B, T)` bool, theta_true
        `(B, T, n)`, theta_s / theta_r if stored, and index `(B, T)` (as in `sample_transitions`).
        At `is_last` slots (an episode's final observation) action and reward are zero padding.
        Where θ^s and θ^r are stored, also the θ chain that acting carried into each window's
        slot `burn_in` (`_theta_chain` of the slot before it), so that a model trained on the
        window from there starts from the θ_{m-1} it acted with.
        mates: also that many segment mates per window (`_segment_mates`): for each, a step of
        the window is drawn uniformly (mate_anchor `(B, K)`, its position after the burn-in),
        then a slot of that step's change segment, before, inside or after the window (within
        `mate_radius` steps for a one-slot segment).
        """
        if length < 1 or burn_in < 0:
            raise ValueError(f"length must be >= 1 and burn_in >= 0, got {length}, {burn_in}")
        length += burn_in
        candidates = np.arange(max(self._size - length + 1, 0))
        step = self._arrays["step"][self._physical(candidates)]
        candidates = candidates[self._stack_ok(candidates, step)]
        if candidates.size == 0:
            raise ValueError(f"no window of {length} slots among {self._size}; add more steps")
        logical = candidates[rng.integers(0, candidates.size, size=batch_size)]
        logical = logical[:, None] + np.arange(length)[None]
        physical = self._physical(logical)
        arrays = self._arrays
        batch = {"obs": self._stacked(logical), "is_first": arrays["step"][physical] == 0,
                 "index": self._written - self._size + logical}
        for key in ("action", "reward", "is_last", "terminated", "change_point", *self._thetas):
            batch[key] = arrays[key][physical]
        if "theta_s" in arrays and "theta_r" in arrays:
            batch.update(self._theta_chain(logical[:, burn_in] - 1))
        if mates:
            anchor = rng.integers(burn_in, length, (batch_size, mates))
            batch.update(self._segment_mates(np.take_along_axis(logical, anchor, 1), mate_radius,
                                             rng))
            batch["mate_anchor"] = anchor - burn_in
        return batch

    def _segment_mates(self, slots: np.ndarray, radius: int, rng: np.random.Generator
                       ) -> dict[str, np.ndarray]:
        """One slot drawn uniformly from the change segment of each of `slots` `(B, K)`
        (logical) or, where that segment is the one slot (continuous change), from the slots
        within `radius` steps of it in its episode, with the slot before each.

        Returns mate_obs / mate_prev_obs `(B, K, d)`, mate_action / mate_prev_action
        `(B, K, m)`, mate_reward `(B, K)`, mate_has_prev (the slot before is the same episode's)
        and mate_acted (the slot's action and reward are not padding) `(B, K)` bool, and
        mate_index `(B, K)` (as `index`). Symbolic observations only."""
        if self.pixels:
            raise ValueError("segment mates are drawn for symbolic observations only")
        first, last = self._segment_starts()[slots], self.segment_ends()[slots]
        mate = first + (rng.random(slots.shape) * (last - first + 1)).astype(np.int64)
        arrays = self._arrays
        if radius:  # one-slot segments (continuous change): the neighbours of the same episode
            near = slots + rng.integers(-radius, radius + 1, slots.shape)
            inside = (near >= 0) & (near < self._size)
            step = arrays["step"][self._physical(np.clip(near, 0, self._size - 1))]
            same = inside & (step - arrays["step"][self._physical(slots)] == near - slots)
            mate = np.where(first == last, np.where(same, near, slots), mate)
        now, before = self._physical(mate), self._physical(np.maximum(mate - 1, 0))
        return {
            "mate_obs": arrays["obs"][now], "mate_action": arrays["action"][now],
            "mate_reward": arrays["reward"][now], "mate_acted": ~arrays["is_last"][now],
            "mate_prev_obs": arrays["obs"][before], "mate_prev_action": arrays["action"][before],
            "mate_has_prev": (mate > 0) & (arrays["step"][now] > 0),
            "mate_index": self._written - self._size + mate,
        }

    def stored(self, key: str) -> np.ndarray:
        """`(len(self), ...)` the array `key` (e.g. theta_s, theta_true) of every kept slot,
        oldest first: what sampling draws from, in the order it was written."""
        if key not in self._arrays:
            raise ValueError(f"the replay stores no {key!r}; it stores {', '.join(self._arrays)}")
        return self._arrays[key][self._physical(np.arange(self._size))]

    def overwrite(self, key: str, values: np.ndarray) -> None:
        """Replace the array `key` of every kept slot, oldest first (the inverse of `stored`)."""
        if key not in self._arrays or key in ("obs", "step"):
            raise ValueError(f"{key!r} is not an overwritable array of this replay")
        values = np.asarray(values, self._arrays[key].dtype)
        expected = (self._size, *self._arrays[key].shape[1:])
        if values.shape != expected:
            raise ValueError(f"{key} values have shape {values.shape}, expected {expected}")
        self._arrays[key][self._physical(np.arange(self._size))] = values

    def observation(self, logical: int | np.ndarray) -> np.ndarray:
        """The observation of kept slot `logical` (0 = oldest) as the env gave it: `(k, H, W, 3)`
        (its stack, rebuilt) or `(d,)`; an array of slots `(*S,)` gives `(*S, ...)`."""
        return self._stacked(np.asarray(logical))

    # --- size and checkpoints --------------------------------------------------------------

    def __len__(self) -> int:
        """Slots held (observations, not transitions)."""
        return self._size

    @property
    def written(self) -> int:
        """Slots written since construction, overwritten ones included."""
        return self._written

    @property
    def nbytes(self) -> int:
        """Memory held by the buffer's arrays, in bytes (allocated for the full capacity)."""
        return sum(array.nbytes for array in self._arrays.values())

    def state_dict(self) -> dict[str, Any]:
        """Arrays (as CPU tensors, loadable with `torch.load(weights_only=True)`) and counters.

        A full buffer shares memory with the tensors; a partly filled one is copied up to its size.
        """
        full = self._size == self.capacity
        arrays = {
            key: torch.from_numpy(array) if full else torch.from_numpy(array[: self._size].copy())
            for key, array in self._arrays.items()
        }
        return {
            "version": STATE_VERSION,
            "obs_shape": list(self.obs_shape),
            "capacity": self.capacity,
            "arrays": arrays,
            "head": self._head,
            "size": self._size,
            "written": self._written,
            "next_step": self._next_step,
            "await_final": self._await_final,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()` into a buffer built with the same shapes and capacity."""
        if state.get("version") != STATE_VERSION:
            raise ValueError(f"replay state version {state.get('version')}, "
                             f"expected {STATE_VERSION}")
        if tuple(state["obs_shape"]) != self.obs_shape or state["capacity"] != self.capacity:
            raise ValueError(f"replay state is for obs {tuple(state['obs_shape'])} × "
                             f"{state['capacity']}, this buffer is {self.obs_shape} × "
                             f"{self.capacity}: build it with the checkpoint's config")
        size = int(state["size"])
        for key, array in self._arrays.items():
            saved = np.asarray(state["arrays"][key])
            if saved.shape[1:] != array.shape[1:] or saved.shape[0] != size:
                raise ValueError(f"replay array {key!r} has shape {saved.shape}, expected "
                                 f"({size}, {', '.join(map(str, array.shape[1:]))})")
            array[:size] = saved
            array[size:] = 0
        self._head, self._size = int(state["head"]), size
        self._written = int(state["written"])
        self._next_step = int(state["next_step"])
        self._await_final = bool(state["await_final"])
