"""Change-factor inference q_φ^s, q_φ^r and CF dynamics p_γ^s, p_γ^r (Alg. A1, A2; Eq. A5, A11).

Inference (D.4: 2×256 MLP + LSTM 256): the LSTM reads the history x_t = [features(o_t),
a_{t-1}, r_{t-1}, change_point_t] (reset at episode starts) and a linear head gives
q(θ_m | θ_{m-1}, τ_{0:t}) = N(μ_t, σ_t²) from [h_t, θ_{m-1}, has_{m-1}], where θ_{m-1} is the value
of the previous change segment (carried across episodes: across-episode change lives there).
θ^s and θ^r have separate networks; `mixed_theta_encoder` uses one network for both (C.5).

CF dynamics (D.4: 2×512, one net per θ dimension): p_γ(θ_{j,m} | C^{θ→θ}_j ⊙ θ_{m-1}) is a
factored Gaussian; before any previous value exists the prior is N(0, I).

With `theta_posterior="segment"` (Alg. A2: θ held between change points) every step of a segment
uses the posterior at the segment's last step in the sequence, and the KL is paid once per segment;
with `"step"` every step uses its own filtered posterior and pays its own KL. For continuous change
(`change_point` True at every step) the two coincide: θ_t per step against p_γ(θ_t | θ_{t-1}).
"""

from __future__ import annotations

import torch
from torch import nn

from pixel_fans.model.config import FNVAEConfig, ModelDims
from pixel_fans.model.factored import FactoredGaussian, bounded_log_std
from pixel_fans.model.nets import EmbedLSTM
from pixel_fans.model.segments import filter_factors, hold, segment_end_index, segment_end_mask
from pixel_fans.model.types import Carry, FactorOutput

Masks = dict[str, torch.Tensor]
Gaussians = dict[str, tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]]


class FactorInference(nn.Module):
    """q_φ: history encoder plus a head over [h_t, θ_prev, has_prev] for `theta_dim` factors."""

    def __init__(self, in_dim: int, hidden: int, lstm_hidden: int, theta_dim: int) -> None:
        super().__init__()
        self.theta_dim = theta_dim
        self.history = EmbedLSTM(in_dim, hidden, lstm_hidden)
        self.head = nn.Linear(lstm_hidden + theta_dim + 1, 2 * theta_dim)

    def posterior(
        self, h: torch.Tensor, theta_prev: torch.Tensor, has_prev: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """h `(B, H)`, theta_prev `(B, p)`, has_prev `(B,)` bool → mean, std `(B, p)`."""
        flag = has_prev.to(h.dtype).unsqueeze(-1)
        out = self.head(torch.cat([h, theta_prev * flag, flag], dim=-1))
        mean, raw = out.chunk(2, dim=-1)
        return mean, bounded_log_std(raw).exp()


class FactorDynamics(nn.Module):
    """p_γ(θ_m | θ_{m-1}; C^{θ→θ}): factored Gaussian; N(0, I) where no θ_{m-1} exists."""

    def __init__(self, theta_dim: int, hidden: int) -> None:
        super().__init__()
        self.gaussian = FactoredGaussian(theta_dim, theta_dim, hidden)

    def forward(
        self, theta_prev: torch.Tensor, has_prev: torch.Tensor, mask: torch.Tensor,
        read: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """theta_prev `(..., p)`, has_prev `(...)` bool, mask `([...,] p, p)` → mean, std
        `(..., p)`. read `(...)` bool: the rows whose prior is used (None: all); the networks
        run only where one is read and a θ_{m-1} exists, the other rows get N(0, I)."""
        computed = has_prev if read is None else has_prev & read
        return self.gaussian(theta_prev, mask, has_prev, computed)  # placeholders stay out of x̄


class ChangeFactors(nn.Module):
    """Both θ groups: inference networks (`s`, `r`, or one `sr`) and CF dynamics p_γ^s, p_γ^r."""

    def __init__(self, dims: ModelDims, config: FNVAEConfig, feature_dim: int) -> None:
        super().__init__()
        self.p, self.q = dims.theta_s_dim, dims.theta_r_dim
        self.mixed = config.mixed_theta_encoder
        self.segmented = config.theta_posterior == "segment"
        history_in = feature_dim + dims.action_dim + 2  # features, a_{t-1}, r_{t-1}, flag
        groups = {"sr": self.p + self.q} if self.mixed else {"s": self.p, "r": self.q}
        self.inference = nn.ModuleDict({
            name: FactorInference(history_in, config.inference_hidden, config.lstm_hidden, size)
            for name, size in groups.items()
        })
        self.dynamics_s = FactorDynamics(self.p, config.cf_dynamics_hidden)
        self.dynamics_r = FactorDynamics(self.q, config.cf_dynamics_hidden)

    def _split(self, value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return value[..., : self.p], value[..., self.p :]

    def infer(
        self, x: torch.Tensor, is_first: torch.Tensor, change_point: torch.Tensor,
        carry: Carry, sample: bool,
    ) -> tuple[FactorOutput, Carry]:
        """x `(B, T, in)` history inputs; is_first / change_point `(B, T)` bool."""
        if self.mixed:
            parts = {"sr": (carry.cf_s_h, carry.cf_s_c,
                            torch.cat([carry.theta_s, carry.theta_r], -1),
                            torch.cat([carry.theta_s_prev, carry.theta_r_prev], -1))}
        else:
            parts = {"s": (carry.cf_s_h, carry.cf_s_c, carry.theta_s, carry.theta_s_prev),
                     "r": (carry.cf_r_h, carry.cf_r_c, carry.theta_r, carry.theta_r_prev)}
        tracks, lstm = {}, {}
        for name, (h0, c0, cur, prev) in parts.items():
            net = self.inference[name]
            assert isinstance(net, FactorInference)
            hs, h, c = net.history.scan(x, is_first, h0, c0)
            tracks[name] = filter_factors(
                net, hs, change_point, cur, carry.has_theta, prev, carry.has_prev, sample
            )
            lstm[name] = (h, c)
        if self.segmented:
            end, rows = segment_end_index(change_point), segment_end_mask(change_point)
        else:
            end = torch.arange(change_point.shape[1], device=x.device).expand_as(change_point)
            rows = torch.ones_like(change_point)

        def both(attr: str) -> tuple[torch.Tensor, torch.Tensor]:
            if self.mixed:
                return self._split(getattr(tracks["sr"], attr))
            return getattr(tracks["s"], attr), getattr(tracks["r"], attr)

        step_s, step_r = both("sample")
        held_s, held_r = hold(step_s, end), hold(step_r, end)
        mean_s, mean_r = both("mean")
        last_s, last_r = both("last")
        prev_s, prev_r = both("last_prev")
        cf_s, cf_r = (lstm["sr"], (carry.cf_r_h, carry.cf_r_c)) if self.mixed else (
            lstm["s"], lstm["r"])
        carry = carry._replace(
            cf_s_h=cf_s[0], cf_s_c=cf_s[1], cf_r_h=cf_r[0], cf_r_c=cf_r[1],
            theta_s=last_s, theta_r=last_r, theta_s_prev=prev_s, theta_r_prev=prev_r,
            has_theta=torch.ones_like(carry.has_theta),
            has_prev=next(iter(tracks.values())).last_has_prev,
        )
        return FactorOutput(held_s, held_r, mean_s, mean_r, step_s, tracks, rows, end), carry

    def kl_parts(self, factors: FactorOutput, masks: Masks) -> Gaussians:
        """(q mean, q std, prior mean, prior std) `(B, T, ·)` for `theta_s`, `theta_r`; the prior
        is computed only on `factors.kl_rows` (N(0, I) elsewhere), the steps whose KL is paid:
        in segment mode one step per segment, so the 2×512 CF networks run on a few rows."""
        if self.mixed:
            t = factors.tracks["sr"]
            (ms, mr), (ss, sr), (ps, pr) = self._split(t.mean), self._split(t.std), self._split(
                t.prev)
            qs = {"theta_s": (ms, ss, ps), "theta_r": (mr, sr, pr)}
            has = t.has_prev
        else:
            s, r = factors.tracks["s"], factors.tracks["r"]
            qs = {"theta_s": (s.mean, s.std, s.prev), "theta_r": (r.mean, r.std, r.prev)}
            has = s.has_prev
        priors = {"theta_s": (self.dynamics_s, masks["theta_s_to_theta_s"]),
                  "theta_r": (self.dynamics_r, masks["theta_r_to_theta_r"])}
        out: Gaussians = {}
        for name, (mean, std, prev) in qs.items():
            net, mask = priors[name]
            prior_mean, prior_std = net(prev, has, mask, factors.kl_rows)
            out[name] = (mean, std, prior_mean, prior_std)
        return out
