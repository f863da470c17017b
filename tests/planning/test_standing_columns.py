"""`StandingTracker` when a batch grows agent columns mid-episode (a slot starts a bigger episode)."""

from __future__ import annotations

from marl_evo.config import EnvConfig
from marl_evo.planning.standing import StandingTracker
from marl_evo.simulation import CrowdSimulation

SMALL = EnvConfig(map_family="empty", arena_size=10.0, pedestrian_number=2, lidar_beams=36, max_neighbours=3)


def test_other_slots_keep_their_still_times_when_columns_grow():
    sim = CrowdSimulation([SMALL, SMALL], robot_controller="static", pedestrian_controller="static")
    sim.reset([1, 2])
    tracker, fresh = StandingTracker(), StandingTracker()
    for _ in range(5):  # steps 0-4: still for at most 0.8 s, nobody standing yet
        assert not tracker.update(sim.state).any()
        sim.step()
    width = sim.state.num_agents
    sim.set_config(0, SMALL.replace(pedestrian_number=5))
    sim.reset([3], [0])  # slot 0 starts a bigger episode: the batch grows
    assert sim.state.num_agents > width
    standing = tracker.update(sim.state)  # slot 1 has now stood still for 1 s; slot 0 just started
    assert standing[1, : width].all() and not standing[0].any()
    assert not fresh.update(sim.state).any()  # a tracker that starts now sees nobody standing yet
