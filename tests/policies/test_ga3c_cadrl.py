"""GA3C-CADRL in torch against the original TensorFlow graph's outputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from marl_evo.policies import GA3C_ACTIONS, GA3CCADRL
from marl_evo.policies.ga3c_cadrl import GA3C_MAX_OTHERS, GA3C_OBS_SIZE
from marl_evo.sensors import ga3c as ga3c_sensor
from marl_evo.sensors.ga3c import ga3c_observation


@pytest.fixture(scope="module")
def net(ga3c_prefix) -> GA3CCADRL:
    return GA3CCADRL.from_tf_checkpoint(ga3c_prefix).eval()


@pytest.fixture(scope="module")
def reference(ga3c_dir: Path):
    with np.load(ga3c_dir / "reference_outputs.npz") as ref:
        return {k: ref[k] for k in ("x", "probs", "value")}


def test_constants():
    assert GA3C_OBS_SIZE == 138 and GA3C_MAX_OTHERS == 19
    assert (ga3c_sensor.GA3C_OBS_SIZE, ga3c_sensor.GA3C_MAX_OTHERS) == (GA3C_OBS_SIZE, GA3C_MAX_OTHERS)
    assert GA3C_ACTIONS.shape == (11, 2)
    np.testing.assert_allclose(GA3C_ACTIONS[:, 0], [1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0])
    s = np.pi / 6
    np.testing.assert_allclose(GA3C_ACTIONS[:, 1], [-s, -s / 2, 0, s / 2, s, -s, 0, s, -s, 0, s])


def test_matches_tensorflow_reference(net, reference):
    with torch.no_grad():
        logits, value = net(torch.from_numpy(reference["x"]))
    probs = torch.softmax(logits, dim=-1).numpy()
    assert logits.shape == (256, 11) and value.shape == (256,)
    np.testing.assert_allclose(probs, reference["probs"], atol=1e-5, rtol=0)
    np.testing.assert_array_equal(probs.argmax(1), reference["probs"].argmax(1))
    np.testing.assert_allclose(value.numpy(), reference["value"], atol=1e-4, rtol=0)
    act = net.act(torch.from_numpy(reference["x"]))
    assert act.dtype == torch.int64
    np.testing.assert_array_equal(act.numpy(), reference["probs"].argmax(1))


def test_batch_invariance(net, reference):
    x = torch.from_numpy(reference["x"][:32])
    with torch.no_grad():
        logits, value = net(x)
        for i in range(0, 32, 5):
            li, vi = net(x[i : i + 1])
            torch.testing.assert_close(li[0], logits[i], atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(vi[0], value[i], atol=1e-5, rtol=1e-5)


def test_slots_past_n_are_ignored(net, reference):
    x = torch.from_numpy(reference["x"][:64]).clone()
    n = x[:, 0].long()
    noisy = x.clone()
    slots = noisy[:, 5:].view(-1, GA3C_MAX_OTHERS, 7)
    unused = torch.arange(GA3C_MAX_OTHERS)[None, :] >= n[:, None]
    slots[unused] = torch.randn(int(unused.sum()), 7, generator=torch.Generator().manual_seed(1)) * 10
    with torch.no_grad():
        a, b = net(x), net(noisy)
    torch.testing.assert_close(a[0], b[0])
    torch.testing.assert_close(a[1], b[1])


def test_zero_others_keeps_lstm_state_zero(net):
    x = torch.zeros(1, GA3C_OBS_SIZE)
    x[0, 1:5] = torch.tensor([3.0, 0.4, 1.2, 0.5])
    with torch.no_grad():
        logits, value = net(x)
        # Same thing by hand: the first layer sees the normalised own state and a zero hidden state.
        host = (x[0, 1:5] - torch.tensor([0.0, 0.0, 1.0, 0.5])) / torch.tensor([5.0, 3.14, 1.0, 1.0])
        z = torch.relu(net.layer1(torch.cat([host, torch.zeros(64)])))
        z = torch.relu(net.fullyconnected1(torch.relu(net.layer2(z))))
    torch.testing.assert_close(logits[0], net.logits_p(z))
    torch.testing.assert_close(value[0], net.logits_v(z)[0])


EXPECTED_SHAPES = {
    "lstm.kernel": (71, 256),
    "lstm.bias": (256,),
    "layer1.weight": (256, 68),
    "layer1.bias": (256,),
    "layer2.weight": (256, 256),
    "layer2.bias": (256,),
    "fullyconnected1.weight": (256, 256),
    "fullyconnected1.bias": (256,),
    "logits_p.weight": (11, 256),
    "logits_p.bias": (11,),
    "logits_v.weight": (1, 256),
    "logits_v.bias": (1,),
}


def test_loaded_network_shapes(net):
    assert {k: tuple(v.shape) for k, v in net.named_parameters()} == EXPECTED_SHAPES


def test_fresh_network_same_architecture():
    torch.manual_seed(123)
    state = torch.random.get_rng_state()
    a = GA3CCADRL.random_init(seed=7)
    b = GA3CCADRL.random_init(seed=7)
    c = GA3CCADRL.random_init(seed=8)
    assert torch.equal(torch.random.get_rng_state(), state)  # seeded init leaves the global RNG alone
    fresh = dict(a.named_parameters())
    assert {k: tuple(v.shape) for k, v in fresh.items()} == EXPECTED_SHAPES
    assert sum(p.numel() for p in fresh.values()) == 170_764
    assert set(a.state_dict()) == set(EXPECTED_SHAPES) | {"input_mean", "input_std"}
    for name, p in fresh.items():
        assert torch.equal(p, dict(b.named_parameters())[name])
        if name.endswith(("kernel", "weight")):
            assert not torch.equal(p, dict(c.named_parameters())[name])
    x = torch.randn(5, GA3C_OBS_SIZE, generator=torch.Generator().manual_seed(0))
    x[:, 0] = torch.tensor([0.0, 1.0, 3.0, 19.0, 7.0])
    logits, value = a(x)
    (logits.sum() + value.sum()).backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in a.parameters())


def test_rejects_wrong_input_size():
    with pytest.raises(ValueError, match="138"):
        GA3CCADRL.random_init(seed=0)(torch.zeros(2, 137))


def _obs_one_env(pos, vel, heading, goal, radius=0.5, v_pref=1.0) -> torch.Tensor:
    n = len(pos)
    obs = ga3c_observation(
        np.array([pos], float),
        np.array([vel], float),
        np.array([heading], float),
        np.full((1, n), radius),
        np.full((1, n), v_pref),
        np.array([goal], float),
        np.ones((1, n), bool),
    )
    return torch.from_numpy(obs[0])


def test_published_policy_turns_towards_its_goal(net):
    # Alone, goal 5 m along +x: pointing left of the goal (positive feature 2) it turns right, and back.
    headings = [0.0, 0.4, -0.4, 1.5, -1.5]
    x = torch.cat([_obs_one_env([(0, 0)], [(0, 0)], [h], [(5, 0)]) for h in headings])
    turn = GA3C_ACTIONS[net.act(x).numpy(), 1]
    assert turn[0] == 0.0
    assert (turn[1::2] < 0).all() and (turn[2::2] > 0).all()


def test_mirror_symmetric_head_on_gives_identical_observations_and_actions(net):
    x = _obs_one_env([(-2, 0), (2, 0)], [(1, 0), (-1, 0)], [0.0, np.pi], [(3, 0), (-3, 0)])
    torch.testing.assert_close(x[0], x[1])
    assert net.act(x)[0] == net.act(x)[1]
