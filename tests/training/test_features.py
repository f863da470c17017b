"""The learner's fixed features computed once per sample: same weights, same actions, really used."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from training_helpers import actor_weights, same, tiny

from marl_evo.training import train
from marl_evo.training.config import resolve_training_config, stored_form
from marl_evo.training.features import FeatureCache, feature_models
from marl_evo.training.run import build_env

FEATURES = {"hidden_dims": [16], "lidar_bins": 12, "approach_features": True, "velocity_obstacle_features": True}


def _config(**changes) -> dict:
    return tiny(actor=dict(FEATURES), critic=dict(FEATURES), **changes)


def test_cached_features_train_the_same_weights(tmp_path):
    cached = train(_config(), tmp_path / "a", name="run", quiet=True, evaluate=False)
    plain = train(_config(), tmp_path / "b", name="run", quiet=True, evaluate=False, cache_features=False)
    assert same(actor_weights(cached), actor_weights(plain))
    critic = [torch.load(sorted(d.glob("model_*.pt"))[-1], weights_only=True)["critic_state_dict"]
              for d in (cached, plain)]
    assert same(*critic)


def test_the_wrapper_adds_the_features_the_model_reads():
    resolved = stored_form(resolve_training_config(_config()))
    env = build_env(resolved)
    try:
        wrapped = FeatureCache.wrap(env, resolved)
        assert wrapped is not env
        obs = wrapped.get_observations()
        keys = [k for k in obs.keys() if str(k).startswith("features:")]
        assert len(keys) == 2  # the actor reads "policy", the critic "critic"
        models = feature_models(resolved, env.get_observations(), int(env.num_actions))
        for key in keys:
            assert torch.equal(obs[key], models[key](env.get_observations()))
        # rsl-rl's writes reach the wrapped environment
        wrapped.episode_length_buf = torch.full_like(env.episode_length_buf, 3)
        assert int(env.episode_length_buf[0]) == 3
        obs2, *_ = wrapped.step(torch.zeros(env.num_envs, env.num_actions))
        assert all(k in obs2.keys() for k in keys)
    finally:
        env.close()


def test_a_model_reads_precomputed_features_instead_of_computing_them():
    from marl_evo.policies.rsl_models import LidarModel

    obs_dim = 36 + 5 + 7 * 3
    x = torch.rand(5, obs_dim)
    td = TensorDict({"policy": x}, batch_size=[5])
    torch.manual_seed(0)
    model = LidarModel(td, {"actor": ["policy"]}, "actor", 2, lidar_beams=36, lidar_bins=12, hidden_dims=[8],
                       approach_features=True, velocity_obstacle_features=True)
    direct = model(td)
    features = model.featurize(td)
    given = model(TensorDict({"policy": x, model.feature_key: features}, batch_size=[5]))
    assert torch.equal(direct, given)
    other = model(TensorDict({"policy": x, model.feature_key: torch.zeros_like(features)}, batch_size=[5]))
    assert not torch.equal(direct, other)


def test_no_wrapper_for_models_without_features():
    resolved = stored_form(resolve_training_config(tiny(actor={"class_name": "rsl_rl.models:MLPModel",
                                                                "hidden_dims": [8],
                                                                "distribution_cfg": {"class_name": "GaussianDistribution"}},
                                                         critic={"class_name": "rsl_rl.models:MLPModel",
                                                                 "hidden_dims": [8]})))
    env = build_env(resolved)
    try:
        assert FeatureCache.wrap(env, resolved) is env
    finally:
        env.close()
