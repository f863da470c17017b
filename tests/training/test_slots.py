"""`CurriculumSlots`: a curriculum deciding the episodes of `CrowdVecEnv`'s slots, seeing every finished
robot episode, redrawing unplaceable ones, and resuming exactly with the environment."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from marl_evo.training.slots import CurriculumSlots
from marl_evo.vec_env import LOG_KEYS, CrowdVecEnv


def _curriculum(name: str, seed: int = 3, first_update: bool = True):
    import dataclasses

    from marl_evo.config import paper_ranges
    from marl_evo.curriculum import load_curriculum, make_curriculum

    parsed = load_curriculum(str(Path(__file__).resolve().parents[2] / 'curricula' / f'{name}.toml'))
    base = paper_ranges().base.replace(lidar_beams=36, max_neighbours=3, time_limit=3.0)
    parsed = dataclasses.replace(parsed, ranges=dataclasses.replace(parsed.ranges, base=base))
    curriculum = make_curriculum(parsed, seed)
    if first_update:
        curriculum.update(0, None)
    return curriculum, base


@pytest.mark.parametrize("name,prefetch_first", [("uniform", True), ("uniform", False), ("ect", True)])
def test_curriculum_slots_resume_exactly(name, prefetch_first):
    """Slots run the curriculum's configs; the state (slot configs and sources included, through the
    plain checkpoint form) restored into a fresh environment, then the curriculum's, continues exactly,
    whether either run draws its scenarios ahead or not."""
    from marl_evo.training.state import from_plain, to_plain

    cur, base = _curriculum(name)
    env = CrowdVecEnv(base, 4, seed=5, map_pool=8, slots=CurriculumSlots(cur), prefetch=prefetch_first)
    # the uniform curriculum's proposals do not depend on what it sees: its scenarios are drawn ahead
    assert (env.prefetcher is not None) == (name == "uniform" and prefetch_first)
    gen = torch.Generator().manual_seed(0)
    actions = [torch.rand(4, 2, generator=gen) * 2 - 1 for _ in range(50)]
    for a in actions[:20]:
        env.step(a)
    saved, saved_cur = to_plain(env.get_state()), to_plain(cur.state_dict())
    assert len(saved["configs"]) == 4 and len(saved["sources"]) == 4
    first = [env.step(a) for a in actions[20:]]

    for prefetch in (False, True):  # resumed with and without drawing ahead
        cur2, _ = _curriculum(name)
        env2 = CrowdVecEnv(base, 4, seed=5, map_pool=8, slots=CurriculumSlots(cur2), prefetch=prefetch)
        env2.set_state(from_plain(saved))  # the environment first, then its curriculum (as a checkpoint does)
        cur2.load_state_dict(from_plain(saved_cur))
        second = [env2.step(a) for a in actions[20:]]
        for (o1, r1, d1, _), (o2, r2, d2, _) in zip(first, second):
            assert torch.equal(o1["policy"], o2["policy"]) and torch.equal(r1, r2) and torch.equal(d1, d2)
        assert env.sim.configs == env2.sim.configs and cur.state_dict()["since"] == cur2.state_dict()["since"]
        env2.close()
    if name == "uniform":
        assert len(set(env.sim.configs)) > 1
        assert ("queued" in saved) == prefetch_first  # proposals drawn ahead travel with the state
    env.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_drawing_a_curriculums_scenarios_ahead_changes_no_episode(seed):
    """With an outcome-free curriculum (uniform) the prefetcher's worker draws the upcoming episodes'
    scenarios: the episodes (configs, seeds, observations, rewards) are those drawn in the loop, and most
    scenarios do come from the worker."""
    runs = []
    for prefetch in (True, False):
        cur, base = _curriculum("uniform", seed=seed)
        env = CrowdVecEnv(base, 4, seed=seed, map_pool=8, slots=CurriculumSlots(cur), prefetch=prefetch)
        gen = torch.Generator().manual_seed(seed)
        steps, seeds, configs = [], [], []
        for i in range(40):
            if prefetch and i == 5:
                env.prefetcher.wait(timeout=120)  # let the worker get ahead (it always is in a long run)
            steps.append(env.step(torch.rand(4, 2, generator=gen) * 2 - 1))
            seeds.append(env.episode_seeds.copy())
            configs.append(list(env.sim.configs))
        runs.append((steps, seeds, configs, env.prefetcher.hits if prefetch else 0))
        env.close()
    (a, seeds_a, configs_a, hits), (b, seeds_b, configs_b, _) = runs
    for (o1, r1, d1, _), (o2, r2, d2, _) in zip(a, b):
        assert torch.equal(o1["policy"], o2["policy"]) and torch.equal(r1, r2) and torch.equal(d1, d2)
    assert all(np.array_equal(x, y) for x, y in zip(seeds_a, seeds_b)) and configs_a == configs_b
    started = len({int(s) for row in seeds_a for s in row})
    assert started > 6 and hits >= started // 2


def test_curriculum_sees_every_finished_robot_episode():
    cur, base = _curriculum("uniform")
    seen = []
    cur.observe = seen.extend
    env = CrowdVecEnv(base, 3, seed=2, map_pool=4, slots=CurriculumSlots(cur))
    proposed = list(env.sim.configs)
    gen = torch.Generator().manual_seed(1)
    logged = {k: [] for k in LOG_KEYS}
    for _ in range(40):
        _, _, _, extras = env.step(torch.rand(3, 2, generator=gen) * 2 - 1)
        for k, v in extras["log"].items():
            logged[k].extend(v.tolist())
    assert len(seen) == len(logged["Episode/success"]) > 3
    assert all(o.training and o.source is None for o in seen)
    assert np.allclose([o.perfscore for o in seen], logged["Episode/perfscore"], atol=1e-5)
    assert [o.length for o in seen] == [int(x) for x in logged["Episode/length"]]
    assert [float(o.success) for o in seen] == logged["Episode/success"]
    assert [float(o.collisions > 0) for o in seen] == logged["Episode/collision"]
    assert all(abs(o.perfscore - (o.goal_term + o.wall_term + o.pedestrian_term)) < 1e-9 for o in seen)
    assert seen[0].config in proposed  # the first finished episode ran a config the curriculum proposed


def test_curriculum_environment_waits_for_the_first_update():
    cur, base = _curriculum("ect", first_update=False)
    env = CrowdVecEnv(base, 2, seed=0, map_pool=2, slots=CurriculumSlots(cur))
    assert float(env.get_observations()["policy"].abs().sum()) == 0.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(torch.zeros(2, 2))
    cur.update(0, None)
    env.reset()
    env.step(torch.zeros(2, 2))
    assert all(c.variables() == cur.current_values() for c in env.sim.configs)
    with pytest.raises(ValueError, match="learn_pedestrians cannot be used with a curriculum"):
        CrowdVecEnv(base, 2, slots=CurriculumSlots(cur), learn_pedestrians=True)


class _Crowded:
    """A stand-in curriculum that proposes one crowded small room, some of whose seeds cannot be placed."""

    name = "crowded"
    updates = 1

    def __init__(self, config):
        self.config, self.seen = config, []

    def propose(self, n):
        from marl_evo.curriculum import Proposal

        return [Proposal(self.config, 7) for _ in range(n)]

    def observe(self, outcomes):
        self.seen.extend(outcomes)


def test_curriculum_episode_that_cannot_be_placed_is_drawn_again():
    from marl_evo.config import paper_ranges

    crowded = paper_ranges().base.replace(
        room_number=1, room_size=0.5004229768435964, corridor_width=0.7224306626010872, convexity=4.0,
        pedestrian_number=24, pedestrian_speed=1.09, pedestrian_policy=0.359, lidar_beams=36, max_neighbours=3,
        time_limit=3.0)
    env = CrowdVecEnv(crowded, 3, seed=0, map_pool=3, slots=CurriculumSlots(_Crowded(crowded)))
    gen = torch.Generator().manual_seed(0)
    for _ in range(16):
        env.step(torch.rand(3, 2, generator=gen) * 2 - 1)
    assert env.slots.placement_redraws > 0 and env.slots.curriculum.seen and {o.source for o in env.slots.curriculum.seen} == {7}
    state = env.get_state()
    again = CrowdVecEnv(crowded, 3, seed=0, map_pool=3, slots=CurriculumSlots(_Crowded(crowded)))
    again.set_state(state)
    a = torch.rand(3, 2, generator=gen) * 2 - 1
    assert torch.equal(env.step(a)[0]["policy"], again.step(a)[0]["policy"])
