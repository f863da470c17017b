"""The PettingZoo face read by TorchRL's PettingZoo wrapper: specs built from the reset fit every step."""

import pytest
import torch
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

import marl_evo
from marl_evo import EnvConfig
from marl_evo.crowd_env import INFO_KEYS

pytestmark = pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested using version")


def _rollout(expose: str, steps: int = 100):
    # max_cycles=30: several episodes in 100 steps, so TorchRL's resets between episodes run too; a
    # collision ends an agent (the default), so with random actions some pedestrians end before the robot
    cfg = EnvConfig(room_number=1, pedestrian_number=3, lidar_beams=16)
    env = PettingZooWrapper(env=marl_evo.parallel_env(cfg, expose=expose, max_cycles=30), use_mask=True, seed=3)
    generator = torch.Generator().manual_seed(0)

    def policy(td):
        for group in env.group_map:
            box = env.full_action_spec[group, "action"].space
            td.set((group, "action"), box.low + torch.rand(box.low.shape, generator=generator) * (box.high - box.low))
        return td

    return env, env.rollout(steps, policy=policy, break_when_any_done=False)


def _robot(x: torch.Tensor) -> torch.Tensor:
    """The robot group's one agent, as a [T] series."""
    return x.reshape(x.shape[0], -1)[:, 0]


@pytest.mark.parametrize("expose", ["robot", "all"])
def test_torchrl_wrapper_runs_100_steps(expose):
    env, td = _rollout(expose)
    assert td.batch_size == (100,)
    groups = {"robot": ["robot_0"]} if expose == "robot" else {"robot": ["robot_0"], "ped": ["ped_0", "ped_1", "ped_2"]}
    assert env.group_map == groups
    for group in groups:
        assert set(td["next", group, "info"].keys()) == set(INFO_KEYS)
    robot = td["next", "robot", "info"]
    done = _robot(td["next", "robot", "done"])
    assert done.any() and torch.equal(_robot(robot["episode_done"]).bool(), done)
    # TorchRL starts a new episode after these steps: for a parallel env (done_on_any by default) as soon
    # as any agent ends, so with expose="all" also when a pedestrian ends before the robot
    reset = td["next", "done"].reshape(100)
    assert reset.sum() >= 3  # at least three episodes ended (every 30 steps at the latest)
    assert torch.equal(reset, done) if expose == "robot" else (reset >= done).all() and (reset > done).any()
    # the reward is the step's PerfScore plus the shaping terms, all from the same step's infos
    reward = _robot(td["next", "robot", "reward"])
    shaped = _robot(robot["perfscore"] + robot["term_progress"] + robot["term_collision"])
    assert torch.allclose(reward, shaped, atol=1e-5)
    # steps count 1, 2, ... within each episode and restart after every end; the episode PerfScore sums
    steps, perfscore, episode = (_robot(robot[k]) for k in ("episode_steps", "perfscore", "episode_perfscore"))
    total, expected = 0.0, 1.0
    for t in range(100):
        assert steps[t] == expected
        total += float(perfscore[t])
        assert float(episode[t]) == pytest.approx(total, abs=1e-4)
        total, expected = (0.0, 1.0) if reset[t] else (total, expected + 1)
    # infos at the reset are part of the spec too: zeros for the step terms, the episode seed set
    first = td["robot", "info"]
    assert _robot(first["episode_steps"])[0] == 0 and _robot(first["perfscore"])[0] == 0
    assert _robot(first["seed"])[0] == _robot(robot["seed"])[0]
    if expose == "all":
        # a pedestrian's last step carries episode_done, and the mask takes it out of the next state
        ended = td["next", "ped", "info", "episode_done"].bool()
        assert torch.equal(ended, td["next", "ped", "done"].squeeze(-1))
        assert (ended & ~done[:, None]).any() and not td["next", "ped", "mask"][ended].any()
