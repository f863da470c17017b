"""Fixed features of the learner computed once per sample, not in every epoch's forward pass.

A model whose input goes through parameter-free features first (`LidarModel`: lidar sectors, the
neighbours' closest approaches, the velocity-obstacle map) declares them with ``feature_key`` and
``featurize``. `FeatureCache` wraps the training environment so that every observation it returns
carries those features under their key: rsl-rl's rollout storage keeps them with the sample, and every
forward pass of every PPO epoch reads them instead of computing them again (the features were about
60% of an update's time). The features are a pure function of each observation row, so training with
and without the cache gives the same weights bit for bit, and a trained policy computes them itself.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from typing import Any

import torch
from tensordict import TensorDict

__all__ = ["FeatureCache", "feature_models"]


def feature_models(config: Mapping[str, Any], obs: TensorDict, num_actions: int) -> dict[str, Callable]:
    """``feature_key -> featurize`` of the config's actor and critic that declare cached features.

    The models are built as stand-ins only for their feature function (which has no parameters);
    torch's random number generator is left as it was, so the learner's own initial weights do not
    change."""
    from rsl_rl.utils import resolve_class

    groups = config["runner"]["obs_groups"]
    out: dict[str, Callable] = {}
    with torch.random.fork_rng(devices=[]):
        for name, output_dim in (("actor", num_actions), ("critic", 1)):
            cfg = copy.deepcopy(dict(config[name]))
            cls, kwargs = resolve_class(cfg)
            if not (hasattr(cls, "feature_key") and hasattr(cls, "featurize")):
                continue
            kwargs.pop("checkpoint", None)
            model = cls(obs, {name: list(groups[name])}, name, output_dim, **kwargs)
            out.setdefault(model.feature_key, model.featurize)
    return out


class FeatureCache:
    """A training environment whose observations also carry the learner's fixed features.

    Everything else (attributes, ``get_state``/``set_state``, writes such as rsl-rl's
    ``episode_length_buf``) goes to the wrapped environment."""

    def __init__(self, env: Any, featurizers: Mapping[str, Callable[[TensorDict], torch.Tensor]], *,
                 share: bool = True) -> None:
        object.__setattr__(self, "env", env)
        object.__setattr__(self, "featurizers", dict(featurizers))
        object.__setattr__(self, "share", bool(share))  # False: once per key (the bench's "before")

    @classmethod
    def wrap(cls, env: Any, config: Mapping[str, Any], *, share: bool = True) -> Any:
        """``env`` wrapped for the config's models, or ``env`` itself when no model declares features."""
        featurizers = feature_models(config, env.get_observations(), int(env.num_actions))
        return cls(env, featurizers, share=share) if featurizers else env

    def _with_features(self, obs: TensorDict) -> TensorDict:
        """``obs`` with every featurizer's features. Keys of the same feature signature whose groups hold
        equal tensors (the actor's ``policy`` and the critic's ``critic`` are the same observation) share
        one computation: the features are a pure function of the rows."""
        out = obs.copy()
        done: list[tuple[str, list[torch.Tensor], torch.Tensor]] = []
        with torch.no_grad():
            for key, featurize in self.featurizers.items():
                signature = key.rsplit(":", 1)[-1]
                sources = [obs[group] for group in key.split(":")[1].split("+")]
                for other_signature, other_sources, value in (done if self.share else []):
                    if other_signature == signature and len(other_sources) == len(sources) and all(
                            a is b or torch.equal(a, b) for a, b in zip(other_sources, sources)):
                        out[key] = value
                        break
                else:
                    out[key] = featurize(obs)
                    done.append((signature, sources, out[key]))
        return out

    def get_observations(self) -> TensorDict:
        return self._with_features(self.env.get_observations())

    def reset(self) -> TensorDict:
        return self._with_features(self.env.reset())

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        obs, rewards, dones, extras = self.env.step(actions)
        return self._with_features(obs), rewards, dones, extras

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self.env, name, value)
