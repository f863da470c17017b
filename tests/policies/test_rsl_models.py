"""The rsl-rl plug-ins: the categorical distribution, GA3C-CADRL as actor/critic, the lidar model, action codes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from marl_evo.controllers.action_codes import decode_actions, decode_continuous, decode_discrete
from marl_evo.policies.ga3c_cadrl import GA3C_ACTIONS, GA3CCADRL
from marl_evo.policies.rsl_models import (
    CategoricalDistribution,
    GA3CActor,
    GA3CCritic,
    LidarModel,
    LidarNetwork,
)


def test_categorical_distribution_matches_torch():
    torch.manual_seed(0)
    dist = CategoricalDistribution(1, 11)
    logits = torch.randn(64, 11)
    dist.update(logits)
    ref = torch.distributions.Categorical(logits=logits)
    sample = dist.sample()
    assert sample.shape == (64, 1) and sample.dtype == torch.float32
    assert ((sample >= 0) & (sample <= 10) & (sample == sample.round())).all()
    torch.testing.assert_close(dist.log_prob(sample), ref.log_prob(sample[:, 0].long()))
    torch.testing.assert_close(dist.entropy, ref.entropy())
    assert torch.equal(dist.deterministic_output(logits)[:, 0].long(), logits.argmax(-1))
    assert torch.equal(dist.as_deterministic_output_module()(logits), dist.deterministic_output(logits))
    (params,) = dist.params
    assert torch.allclose(dist.kl_divergence((params,), (params,)), torch.zeros(64), atol=1e-6)
    other = torch.log_softmax(torch.randn(64, 11), -1)
    kl = dist.kl_divergence((params,), (other,))
    torch.testing.assert_close(kl, torch.distributions.kl_divergence(ref, torch.distributions.Categorical(logits=other)))
    assert dist.std.shape == (64, 1) and (dist.std >= 0).all()
    with pytest.raises(ValueError, match="output_dim must be 1"):
        CategoricalDistribution(2)


def _obs(dim: int, n: int = 5) -> TensorDict:
    return TensorDict({"policy": torch.randn(n, dim)}, batch_size=[n])


def test_ga3c_actor_and_critic_start_from_the_published_network(ga3c_prefix):
    x = torch.from_numpy(np.load(ga3c_prefix.rsplit("/", 1)[0] + "/reference_outputs.npz")["x"][:32])
    obs = TensorDict({"policy": x}, batch_size=[len(x)])
    groups = {"actor": ["policy"], "critic": ["policy"]}
    actor = GA3CActor(obs, groups, "actor", 1, checkpoint=ga3c_prefix)
    critic = GA3CCritic(obs, groups, "critic", 1, checkpoint=ga3c_prefix)
    net = GA3CCADRL.from_tf_checkpoint(ga3c_prefix)
    logits, value = net(x)
    with torch.no_grad():
        assert torch.equal(actor(obs)[:, 0].long(), logits.argmax(-1))
        torch.testing.assert_close(critic(obs), value[:, None])
        sample = actor(obs, stochastic_output=True)
    assert sample.shape == (32, 1)
    torch.testing.assert_close(actor.output_entropy, torch.distributions.Categorical(logits=logits).entropy())


def test_ga3c_seeded_random_init():
    obs = _obs(138)
    a = GA3CActor(obs, {"actor": ["policy"]}, "actor", 1, seed=3)
    b = GA3CActor(obs, {"actor": ["policy"]}, "actor", 1, seed=3)
    assert all(torch.equal(p, q) for p, q in zip(a.parameters(), b.parameters()))
    with pytest.raises(ValueError, match="size 138"):
        GA3CActor(_obs(20), {"actor": ["policy"]}, "actor", 1)


def test_lidar_model_shapes_and_checks():
    dim = 36 + 5 + 7 * 3
    obs = _obs(dim)
    obs["policy"][:, :36] = torch.rand(5, 36) * 6
    groups = {"actor": ["policy"], "critic": ["policy"]}
    actor = LidarModel(obs, groups, "actor", 2, lidar_beams=36, lidar_bins=12, hidden_dims=[16],
                       distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.5})
    critic = LidarModel(obs, groups, "critic", 1, lidar_beams=36, lidar_bins=12, hidden_dims=[16])
    assert actor(obs).shape == (5, 2) and critic(obs).shape == (5, 1)
    assert actor(obs, stochastic_output=True).shape == (5, 2)
    with pytest.raises(ValueError, match="does not fit a 'full' observation"):
        LidarModel(_obs(40), groups, "critic", 1, lidar_beams=36)
    with pytest.raises(ValueError, match="must divide"):
        LidarModel(obs, groups, "critic", 1, lidar_beams=36, lidar_bins=7)


def test_approach_features_are_the_constant_velocity_closest_approach():
    net = LidarNetwork(36 + 5 + 7 * 2, 2, lidar_beams=36, lidar_bins=12, approach_features=True)
    x = torch.zeros(1, 36 + 5 + 14)
    x[0, 36:38] = torch.tensor([5.0, 0.0])  # goal 5 m ahead
    x[0, 38:41] = torch.tensor([1.0, 1.0, 0.5])  # own speed 1 m/s, preferred 1 m/s, radius 0.5 m
    # slot 0: 3 m ahead, 1 m to the left, closing at 2 m/s (it walks at 1 m/s towards us); slot 1: empty
    x[0, 41:48] = torch.tensor([3.0, 1.0, -2.0, 0.0, 0.3, 2.2, 1.0])
    feats = net._approach(x[:, 41:].reshape(1, 2, 7), x[:, 38:41])[0]
    reach = 0.5 + 0.3
    # as observed: closest after 1.5 s at 1 m (the lateral offset); standing still: after 3 s, also 1 m
    assert feats[0].tolist() == pytest.approx([1.5 / 5, (1.0 - reach) / 5, 3.0 / 5, (1.0 - reach) / 5])
    assert feats[1].tolist() == [0.0] * 4  # masked
    assert net.features(x).shape == (1, 12 + 6 + 2 * (7 + 4))
    assert LidarNetwork(36 + 5 + 14, 2, lidar_beams=36, lidar_bins=12).features(x).shape == (1, 12 + 6 + 2 * 7)


def test_velocity_obstacle_features_mark_the_velocities_that_hit_a_neighbour():
    net = LidarNetwork(36 + 5 + 7 * 2, 2, lidar_beams=36, lidar_bins=12, velocity_obstacle_features=True)
    x = torch.zeros(1, 36 + 5 + 14)
    x[0, 38:41] = torch.tensor([0.0, 1.0, 0.5])  # standing, preferred speed 1 m/s, radius 0.5 m
    x[0, 41:48] = torch.tensor([2.0, 0.0, 0.0, 0.0, 0.3, 1.2, 1.0])  # a standing neighbour 2 m straight ahead
    vo = net._velocity_obstacles(x[:, 41:].reshape(1, 2, 7), x[:, 38:41])[0]
    assert len(vo) == 1 + net.VO_HEADINGS * len(net.VO_SPEEDS)
    assert vo[0].item() == pytest.approx((2.0 - 0.8) / 2)  # standing still keeps the 1.2 m clearance
    full = vo[1 + 2 * net.VO_HEADINGS :]  # full speed, headings 0, 22.5, ... degrees
    assert full[0].item() == pytest.approx(-0.8 / 2)  # straight ahead passes through it
    assert full[net.VO_HEADINGS // 2].item() == pytest.approx(0.6)  # straight back: it stays 1.2 m away
    assert (full[1:4] > full[0]).all()  # turning away helps
    x[0, 47] = 0.0  # no neighbour: every velocity is free
    assert (net._velocity_obstacles(x[:, 41:].reshape(1, 2, 7), x[:, 38:41]) == 1.0).all()
    assert net.features(x).shape == (1, 12 + 6 + 2 * 7 + len(vo))


def test_action_codes():
    np.testing.assert_allclose(decode_discrete(np.array([0, 6, 10]), np.array([2.0, 1.0, 1.0])),
                               GA3C_ACTIONS[[0, 6, 10]] * [[2.0, 1], [1.0, 1], [1.0, 1]])
    np.testing.assert_array_equal(decode_discrete(np.array([-3.0, 42.0]), np.ones(2)), GA3C_ACTIONS[[0, 10]])
    out = decode_continuous(np.array([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.5], [5.0, -7.0]]), np.full(4, 1.5), 0.4)
    np.testing.assert_allclose(out, [[0.0, -0.4], [1.5, 0.4], [0.75, 0.2], [1.5, -0.4]])
    np.testing.assert_allclose(decode_actions(np.array([[2.0]]), "discrete", np.ones(1), 0.5), GA3C_ACTIONS[[2]])
    with pytest.raises(ValueError, match="unknown action kind"):
        decode_actions(np.zeros((1, 2)), "joystick", np.ones(1), 0.5)


def test_lidar_model_reads_the_memory_block_of_full_memory_observations():
    dim = 36 + 5 + (7 + 8) * 3
    obs = _obs(dim)
    groups = {"actor": ["policy"], "critic": ["policy"]}
    critic = LidarModel(obs, groups, "critic", 1, lidar_beams=36, lidar_bins=12, hidden_dims=[16],
                        neighbour_memory=True, approach_features=True)
    assert critic(obs).shape == (5, 1)
    plain = LidarNetwork(36 + 5 + 7 * 3, 1, lidar_beams=36, lidar_bins=12, approach_features=True)
    net = critic.mlp
    # the memory block adds 8 scaled features per slot; the rest are the "full" observation's
    full = net.features(obs["policy"])
    assert full.shape[1] == plain.features(obs["policy"][:, : 36 + 5 + 21]).shape[1] + 8 * 3
    changed = obs["policy"].clone()
    changed[:, 36 + 5 + 21 :] += 1.0
    assert not torch.equal(net.features(changed), full)
    assert net.feature_signature.endswith("_memory") and not plain.feature_signature.endswith("_memory")
    with pytest.raises(ValueError, match="does not fit a 'full\\+memory' observation"):
        LidarModel(_obs(36 + 5 + 7 * 3), groups, "critic", 1, lidar_beams=36, neighbour_memory=True)
