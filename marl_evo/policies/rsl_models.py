"""Models and distributions that plug into rsl-rl-lib (``class_name`` strings).

rsl-rl builds its actor and critic from ``{"class_name": ..., **kwargs}`` tables; every class here is
reachable as ``"marl_evo.policies.rsl_models:NAME"``:

* `CategoricalDistribution`: an rsl-rl `Distribution` over the 11 GA3C-CADRL actions. The action is
  one float per agent, the index (rsl-rl's action tensor is [B, 1]); the network outputs 11 logits.
* `GA3CActor` / `GA3CCritic`: the GA3C-CADRL network (`marl_evo.policies.ga3c_cadrl.GA3CCADRL`) as
  rsl-rl models on the "ga3c" observation, optionally starting from the published checkpoint, so PPO
  fine-tunes it (the actor reads the policy head, the critic its own copy's value head).
* `LidarModel`: a from-scratch model on the "full" observation: the lidar min-pooled into sectors,
  the goal in polar form, the agent's own state and the neighbour slots, each scaled by fixed
  constants, through an MLP. With a Gaussian distribution it gives continuous actions.

The action codes these models' outputs are decoded with are `marl_evo.controllers.action_codes`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP
from rsl_rl.modules.distribution import Distribution
from tensordict import TensorDict
from torch import Tensor, nn

from marl_evo.controllers.action_codes import GA3C_ACTIONS
from marl_evo.policies.ga3c_cadrl import GA3C_OBS_SIZE, GA3CCADRL
from marl_evo.sensors.observation import NEIGHBOUR_FEATURES, FullLayout
from marl_evo.sensors.tracking import MEMORY_FEATURES

__all__ = [
    "CategoricalDistribution",
    "GA3CActor",
    "GA3CCritic",
    "GA3CNetwork",
    "LidarModel",
    "LidarNetwork",
]

NUM_GA3C_ACTIONS = len(GA3C_ACTIONS)


# ---------------------------------------------------------------------------------- distribution
class CategoricalDistribution(Distribution):
    """A categorical distribution over ``num_categories`` actions for rsl-rl.

    The model outputs logits [B, num_categories]; an action is the category index as a float, shaped
    [B, 1] (``output_dim`` must be 1). ``params`` are the normalised log-probabilities, so rsl-rl's
    adaptive learning-rate schedule gets an exact KL divergence.
    """

    def __init__(self, output_dim: int = 1, num_categories: int = NUM_GA3C_ACTIONS) -> None:
        if output_dim != 1:
            raise ValueError(f"CategoricalDistribution draws one index per agent: output_dim must be 1, got {output_dim}")
        if num_categories < 2:
            raise ValueError(f"CategoricalDistribution needs at least 2 categories, got {num_categories}")
        super().__init__(output_dim)
        self.num_categories = int(num_categories)
        self._log_probs: Tensor | None = None
        self.register_buffer("_index", torch.arange(self.num_categories, dtype=torch.float32), persistent=False)

    def update(self, mlp_output: Tensor) -> None:
        self._log_probs = torch.log_softmax(mlp_output, dim=-1)

    def sample(self) -> Tensor:
        probs = self._log_probs.exp()
        return torch.multinomial(probs.reshape(-1, self.num_categories), 1).reshape(*probs.shape[:-1], 1).float()

    def deterministic_output(self, mlp_output: Tensor) -> Tensor:
        return mlp_output.argmax(dim=-1, keepdim=True).float()

    def as_deterministic_output_module(self) -> nn.Module:
        return _ArgmaxOutput()

    @property
    def input_dim(self) -> int:
        return self.num_categories

    @property
    def probs(self) -> Tensor:
        return self._log_probs.exp()

    @property
    def mean(self) -> Tensor:
        """The expected index [B, 1] (for logging)."""
        return (self.probs * self._index).sum(-1, keepdim=True)

    @property
    def std(self) -> Tensor:
        """The standard deviation of the index [B, 1] (what rsl-rl logs as the policy's spread)."""
        mean = self.mean
        var = (self.probs * (self._index - mean) ** 2).sum(-1, keepdim=True)
        return var.clamp_min(0.0).sqrt()

    @property
    def entropy(self) -> Tensor:
        return -(self.probs * self._log_probs).sum(-1)

    @property
    def params(self) -> tuple[Tensor, ...]:
        return (self._log_probs,)

    def log_prob(self, outputs: Tensor) -> Tensor:
        index = outputs.reshape(*outputs.shape[:-1], 1).round().long().clamp(0, self.num_categories - 1)
        return self._log_probs.gather(-1, index).squeeze(-1)

    def kl_divergence(self, old_params: tuple[Tensor, ...], new_params: tuple[Tensor, ...]) -> Tensor:
        (old,), (new,) = old_params, new_params
        return (old.exp() * (old - new)).sum(-1)


class _ArgmaxOutput(nn.Module):
    def forward(self, mlp_output: Tensor) -> Tensor:
        return mlp_output.argmax(dim=-1, keepdim=True).float()


# ---------------------------------------------------------------------------------------- GA3C-CADRL
class GA3CNetwork(nn.Module):
    """GA3C-CADRL as an rsl-rl network (``network_cfg``): logits [B, 11] or value [B, 1].

    ``checkpoint``: a TensorFlow checkpoint prefix to start from (the published weights), or None for
    TensorFlow's default initialisation seeded by ``seed`` (None: the global torch generator).
    """

    def __init__(
        self,
        input_dim: int,
        output_dim: int,
        checkpoint: str | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__()
        if input_dim != GA3C_OBS_SIZE:
            raise ValueError(f"GA3C-CADRL reads the 'ga3c' observation of size {GA3C_OBS_SIZE}, got {input_dim}")
        if output_dim not in (1, NUM_GA3C_ACTIONS):
            raise ValueError(f"GA3C-CADRL outputs 11 logits (actor) or one value (critic), not {output_dim}")
        self.head = "value" if output_dim == 1 else "policy"
        self.net = GA3CCADRL.from_tf_checkpoint(checkpoint) if checkpoint else GA3CCADRL.random_init(seed)

    @property
    def output_layer(self) -> nn.Linear:
        return self.net.logits_v if self.head == "value" else self.net.logits_p

    def forward(self, x: Tensor) -> Tensor:
        logits, value = self.net(x)
        return value[:, None] if self.head == "value" else logits


class GA3CActor(MLPModel):
    """The GA3C-CADRL policy as an rsl-rl actor with a categorical distribution over its 11 actions."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        checkpoint: str | None = None,
        seed: int | None = None,
        distribution_cfg: dict | None = None,
    ) -> None:
        super().__init__(
            obs,
            obs_groups,
            obs_set,
            output_dim,
            obs_normalization=False,  # the network normalises its input itself
            network_cfg={"class_name": GA3CNetwork, "checkpoint": checkpoint, "seed": seed},
            distribution_cfg=distribution_cfg or {"class_name": CategoricalDistribution},
        )


class GA3CCritic(MLPModel):
    """The GA3C-CADRL value head (on its own copy of the network) as an rsl-rl critic."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        checkpoint: str | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(
            obs,
            obs_groups,
            obs_set,
            output_dim,
            obs_normalization=False,
            network_cfg={"class_name": GA3CNetwork, "checkpoint": checkpoint, "seed": seed},
        )


# ------------------------------------------------------------------------------------ from scratch
def closest_approach(px: Tensor, py: Tensor, wx: Tensor, wy: Tensor, horizon: float) -> tuple[Tensor, Tensor]:
    """(time in [0, horizon], centre distance) of the closest approach of a point at (px, py) moving at
    (wx, wy) relative to the origin; x and y kept apart (three times faster than [..., 2] tensors)."""
    speed2 = (wx * wx + wy * wy).clamp_min(1e-6)
    t = (-(px * wx + py * wy) / speed2).clamp(0.0, horizon)
    dx, dy = px + wx * t, py + wy * t
    return t, torch.sqrt(dx * dx + dy * dy)


class LidarNetwork(nn.Module):
    """A small network on the "full" observation (see `marl_evo.sensors.observation.FullLayout`).

    Features, all with fixed scales so that no running normalisation is needed: the lidar min-pooled
    into ``lidar_bins`` sectors, divided by ``lidar_range``; the goal as (distance / 10, unit
    vector); own speed / preferred speed, preferred speed, radius; each neighbour slot as position / 5,
    relative velocity / 2, radius, clearance / 5 and its mask. With ``approach_features`` each slot also
    gets the closest approach if both keep their velocities and if the agent stopped (time / 5,
    clearance / 5, within ``APPROACH_HORIZON`` seconds): what a constant-velocity predictor sees, given
    to the network rather than left for it to learn. With ``velocity_obstacle_features``, for each of
    a fixed set of candidate velocities (`VO_HEADINGS` headings in the agent's frame x `VO_SPEEDS`
    fractions of the preferred speed, and standing still) the smallest clearance to any neighbour over
    the next `VO_HORIZON` seconds if the agent moved at that velocity and the neighbours kept theirs
    (a velocity-obstacle map; clearance / 2, clipped to [-1, 1]). With ``neighbour_memory`` the input is
    a "full+memory" observation and each slot also gets its memory features (turn rate [rad/s], the
    turning points' flags, positions / 5 and distance / 5; `marl_evo.sensors.tracking.memory_features`).
    An MLP maps them to the output.
    """

    APPROACH_HORIZON = 5.0
    VO_HORIZON = 2.5
    VO_HEADINGS = 16
    VO_SPEEDS = (1 / 3, 2 / 3, 1.0)

    def __init__(
        self,
        input_dim: int,
        output_dim: int | Sequence[int],
        lidar_beams: int = 360,
        lidar_bins: int = 36,
        lidar_range: float = 6.0,
        hidden_dims: Sequence[int] = (256, 256),
        activation: str = "elu",
        approach_features: bool = False,
        velocity_obstacle_features: bool = False,
        neighbour_memory: bool = False,
    ) -> None:
        super().__init__()
        self.neighbour_memory = bool(neighbour_memory)
        rest = input_dim - lidar_beams - 5
        slot = NEIGHBOUR_FEATURES + (MEMORY_FEATURES if self.neighbour_memory else 0)
        if rest < 0 or rest % slot:
            kind = "full+memory" if self.neighbour_memory else "full"
            raise ValueError(
                f"observation size {input_dim} does not fit a '{kind}' observation with {lidar_beams} lidar beams "
                f"(expected {lidar_beams} + 5 + {slot} x neighbours)"
            )
        if lidar_bins < 1 or lidar_beams % lidar_bins:
            raise ValueError(f"lidar_bins = {lidar_bins} must divide lidar_beams = {lidar_beams}")
        self.layout = FullLayout(lidar_beams, rest // slot, self.neighbour_memory)
        self.lidar_bins = int(lidar_bins)
        self.lidar_range = float(lidar_range)
        scale = torch.tensor([1 / 5, 1 / 5, 1 / 2, 1 / 2, 1.0, 1 / 5, 1.0])
        self.register_buffer("neighbour_scale", scale)
        self.approach_features = bool(approach_features)
        per_slot = NEIGHBOUR_FEATURES + (4 if self.approach_features else 0)
        if self.neighbour_memory:
            per_slot += MEMORY_FEATURES
            memory_scale = torch.tensor([1.0, 1.0, 1 / 5, 1 / 5, 1 / 5, 1.0, 1 / 5, 1 / 5])
            self.register_buffer("memory_scale", memory_scale, persistent=False)
        features = self.lidar_bins + 3 + 3 + per_slot * self.layout.max_neighbours
        self.velocity_obstacle_features = bool(velocity_obstacle_features)
        if self.velocity_obstacle_features:
            angle = torch.arange(self.VO_HEADINGS) * (2 * math.pi / self.VO_HEADINGS)
            unit = torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)
            fractions = torch.tensor(self.VO_SPEEDS, dtype=torch.float32)
            candidates = torch.cat([torch.zeros(1, 2), (fractions[:, None, None] * unit).reshape(-1, 2)])
            self.register_buffer("vo_candidates", candidates, persistent=False)  # [C, 2] x v_pref
            features += len(candidates)
        self.mlp = MLP(features, output_dim, list(hidden_dims), activation)

    @property
    def output_layer(self) -> nn.Linear:
        return self.mlp.output_layer

    @property
    def feature_signature(self) -> str:
        """What the features depend on besides the observation (equal signatures: equal features)."""
        return (f"beams{self.layout.lidar_beams}_bins{self.lidar_bins}_range{self.lidar_range:g}_"
                f"n{self.layout.max_neighbours}_approach{int(self.approach_features)}_"
                f"vo{int(self.velocity_obstacle_features)}" + ("_memory" if self.neighbour_memory else ""))

    def features(self, x: Tensor) -> Tensor:
        """The fixed (parameter-free) features of observations [B, D]; a pure function of each row."""
        lay = self.layout
        b = x.shape[0]
        lidar = x[:, lay.lidar].reshape(b, self.lidar_bins, -1).amin(-1) / self.lidar_range
        goal = x[:, lay.goal]
        dist = goal.norm(dim=-1, keepdim=True)
        unit = goal / dist.clamp_min(1e-6)
        own = x[:, lay.self_state]
        v_pref = own[:, 1:2]
        own = torch.cat([own[:, :1] / v_pref.clamp_min(1e-6), v_pref, own[:, 2:3]], dim=-1)
        raw = x[:, lay.neighbours].reshape(b, -1, NEIGHBOUR_FEATURES)
        neigh = raw * self.neighbour_scale
        if self.approach_features:
            neigh = torch.cat([neigh, self._approach(raw, x[:, lay.self_state])], dim=-1)
        if self.neighbour_memory:
            memory = x[:, lay.memory_block].reshape(b, -1, MEMORY_FEATURES) * self.memory_scale
            neigh = torch.cat([neigh, memory], dim=-1)
        parts = [lidar, (dist / 10.0).clamp(max=3.0), unit, own, neigh.reshape(b, -1)]
        if self.velocity_obstacle_features:
            parts.append(self._velocity_obstacles(raw, x[:, lay.self_state]))
        return torch.cat(parts, dim=-1)

    def _velocity_obstacles(self, raw: Tensor, own: Tensor) -> Tensor:
        """[B, C]: for each candidate velocity, the smallest clearance to any neighbour within the horizon
        (neighbours at their observed velocities), / 2 and clipped to [-1, 1]; 1 with no neighbour."""
        px, py = raw[..., 0][:, None, :], raw[..., 1][:, None, :]
        their_x = (raw[..., 2] + own[:, 0:1])[:, None, :]  # relative + own velocity (along the heading)
        their_y = raw[..., 3][:, None, :]
        v_pref = own[:, 1, None, None]
        wx = their_x - self.vo_candidates[:, 0][None, :, None] * v_pref  # [B, C, S] relative velocity
        wy = their_y - self.vo_candidates[:, 1][None, :, None] * v_pref
        _, distance = closest_approach(px, py, wx, wy, self.VO_HORIZON)
        gap = distance - (raw[..., 4] + own[:, 2:3])[:, None, :]
        gap = torch.where(raw[..., 6][:, None, :] > 0, gap, torch.full_like(gap, 2.0))
        return (gap.amin(dim=-1) / 2.0).clamp(-1.0, 1.0)

    def _approach(self, raw: Tensor, own: Tensor) -> Tensor:
        """[B, slots, 4]: (time, clearance) of the closest approach for the relative velocity as observed
        and for a standing agent (the neighbour's own velocity; the agent moves along its heading)."""
        px, py, vx, vy = raw[..., 0], raw[..., 1], raw[..., 2], raw[..., 3]
        reach = raw[..., 4] + own[:, 2:3]
        out = []
        for wx in (vx, vx + own[:, 0:1]):  # as observed; standing (the agent moves along its heading)
            t, distance = closest_approach(px, py, wx, vy, self.APPROACH_HORIZON)
            out += [t / self.APPROACH_HORIZON, ((distance - reach) / 5.0).clamp(-1.0, 2.0)]
        mask = raw[..., 6]
        return torch.stack(out, dim=-1) * mask[..., None]

    def forward(self, x: Tensor) -> Tensor:
        return self.mlp(self.features(x))


class LidarModel(MLPModel):
    """`LidarNetwork` as an rsl-rl model: an actor (give ``distribution_cfg``, e.g. a Gaussian) or a critic.

    The network's features have no parameters, so a training loop can compute them once per sample
    (`featurize`) and hand them over in the observation under `feature_key`
    (`marl_evo.training.features.FeatureCache`): the model then reads them instead of computing them
    again in every epoch's forward pass. Without that key it computes them itself, with the same result.
    """

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        lidar_beams: int = 360,
        lidar_bins: int = 36,
        lidar_range: float = 6.0,
        hidden_dims: Sequence[int] = (256, 256),
        activation: str = "elu",
        approach_features: bool = False,
        velocity_obstacle_features: bool = False,
        neighbour_memory: bool = False,
        distribution_cfg: dict | None = None,
    ) -> None:
        super().__init__(
            obs,
            obs_groups,
            obs_set,
            output_dim,
            obs_normalization=False,
            network_cfg={
                "class_name": LidarNetwork,
                "lidar_beams": lidar_beams,
                "lidar_bins": lidar_bins,
                "lidar_range": lidar_range,
                "hidden_dims": list(hidden_dims),
                "activation": activation,
                "approach_features": approach_features,
                "velocity_obstacle_features": velocity_obstacle_features,
                "neighbour_memory": neighbour_memory,
            },
            distribution_cfg=distribution_cfg,
        )

    @property
    def feature_key(self) -> str:
        """The observation key under which precomputed features of this model's input are read."""
        return f"features:{'+'.join(self.obs_groups)}:{self.mlp.feature_signature}"

    def featurize(self, obs: TensorDict) -> Tensor:
        """The network's fixed features of this model's observation groups."""
        return self.mlp.features(torch.cat([obs[group] for group in self.obs_groups], dim=-1))

    def get_latent(self, obs: TensorDict, masks: Tensor | None = None, hidden_state: Any = None) -> Tensor:
        """The features: precomputed ones when the observation carries them, else computed here."""
        key = self.feature_key
        if key in obs.keys():
            return obs[key]
        return self.featurize(obs)

    def forward(self, obs: TensorDict, masks: Tensor | None = None, hidden_state: Any = None,
                stochastic_output: bool = False) -> Tensor:
        """`MLPModel.forward` on the features (the network's MLP only; the features are the latent)."""
        output = self.mlp.mlp(self.get_latent(obs, masks, hidden_state))
        if self.distribution is not None:
            if stochastic_output:
                self.distribution.update(output)
                return self.distribution.sample()
            return self.distribution.deterministic_output(output)
        return output
