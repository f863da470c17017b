"""Estimated sensing: other agents seen at noisy positions, their velocities estimated.

On a robot, other agents' velocities are not observed (the paper's appendix): they are estimated from
positions, which are noisy. `EnvConfig.sensing_noise` (standard deviation [m] of Gaussian noise on every
observed position of another agent; 0 = exact) and `EnvConfig.velocity_estimate` say how:

* ``"exact"``: the true velocities (positions still noisy where ``sensing_noise`` > 0);
* ``"difference"``: the last step's displacement of the noisy positions over ``dt``;
* ``"kalman"``: a constant-velocity Kalman filter per agent over the noisy positions (white-acceleration
  process noise ``KALMAN_ACCELERATION``); positions and velocities are its estimates.

`EstimatedSensing` wraps any controller: each step it measures every agent (noise counter-based on the
episode key, the step and the agent, so an episode is the same batched or alone), updates the estimates
of each environment slot (reset with the episode), and hands the wrapped controller a view of the world
state in which the agents it does not drive are where the estimates put them (its own agents keep their
true state: their odometry), building the wrapped controller's observation from that view.
With the defaults (no noise, exact velocities) nothing is wrapped: observations stay bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from marl_evo.config import VELOCITY_ESTIMATES
from marl_evo.controllers.base import Controller
from marl_evo.rng import counter_uniform
from marl_evo.sensors.observation import observe
from marl_evo.world.state import WorldState

__all__ = ["KALMAN_ACCELERATION", "VELOCITY_ESTIMATES", "ConstantVelocityKalman", "EstimatedSensing", "position_noise"]

KALMAN_ACCELERATION = 1.0
"""Spectral density [m^2/s^3] of the filter's white-acceleration process noise (walkers change speed
and direction by about 1 m/s within a second)."""
KALMAN_INITIAL_SPEED = 1.0
"""Standard deviation [m/s] of a new track's velocity (it starts at rest)."""
_NOISE_SLOT = 7919
"""Counter slot of the sensing noise (apart from the simulation's own draws)."""


def position_noise(state: WorldState, sigma: float) -> np.ndarray:
    """Gaussian noise [E, N, 2] of standard deviation ``sigma`` for this step's position measurements
    (Box-Muller on counter-based uniforms of (episode key, step, agent))."""
    e, n = state.pos.shape[:2]
    agents = np.arange(n)[None, :]
    u1 = counter_uniform(state.key[:, None], state.step_count[:, None], agents, _NOISE_SLOT)
    u2 = counter_uniform(state.key[:, None], state.step_count[:, None], agents, _NOISE_SLOT + 1)
    r = sigma * np.sqrt(-2.0 * np.log1p(-u1))
    return np.stack([r * np.cos(2.0 * np.pi * u2), r * np.sin(2.0 * np.pi * u2)], axis=-1)


class ConstantVelocityKalman:
    """Constant-velocity Kalman filters of every agent of a batch, x and y alike (one shared 2 x 2
    covariance per agent: the axes are independent with equal noise).

    Args:
        sigma: measurement noise standard deviation [m].
        acceleration: process noise spectral density [m^2/s^3].
    """

    def __init__(self, sigma: float, acceleration: float = KALMAN_ACCELERATION) -> None:
        self.r = max(float(sigma), 1e-6) ** 2
        self.q = float(acceleration)
        self.pos: np.ndarray | None = None  # [E, N, 2]
        self.vel: np.ndarray | None = None  # [E, N, 2]
        self.cov: np.ndarray | None = None  # [E, N, 3]: var(p), cov(p, v), var(v)
        self.started: np.ndarray | None = None  # [E, N] a track exists

    def reset(self, envs: np.ndarray) -> None:
        """Drop the tracks of environments ``envs``."""
        if self.started is not None:
            self.started[np.asarray(envs, dtype=np.int64)] = False

    def update(self, z: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predict by ``dt`` [E] and correct with measurements ``z`` [E, N, 2]; (positions, velocities)."""
        e, n = z.shape[:2]
        if self.pos is None or self.pos.shape[:2] != (e, n):
            self.pos, self.vel = z.copy(), np.zeros_like(z)
            self.cov = np.zeros((e, n, 3))
            self.started = np.zeros((e, n), bool)
        dt = np.asarray(dt, dtype=np.float64)[:, None]
        p, c, v = self.cov[..., 0], self.cov[..., 1], self.cov[..., 2]
        # predict: x <- F x, P <- F P F' + Q (white acceleration)
        pos = self.pos + self.vel * dt[..., None]
        p = p + 2.0 * dt * c + dt * dt * v + self.q * dt**3 / 3.0
        c = c + dt * v + self.q * dt**2 / 2.0
        v = v + self.q * dt
        # correct with the position measurement
        s = p + self.r
        kp, kv = p / s, c / s
        innov = z - pos
        pos = pos + kp[..., None] * innov
        vel = self.vel + kv[..., None] * innov
        p, c, v = (1.0 - kp) * p, (1.0 - kp) * c, v - kv * c
        new = ~self.started
        self.pos = np.where(new[..., None], z, pos)
        self.vel = np.where(new[..., None], 0.0, vel)
        self.cov = np.stack(
            [np.where(new, self.r, p), np.where(new, 0.0, c), np.where(new, KALMAN_INITIAL_SPEED**2, v)], axis=-1
        )
        self.started[:] = True
        return self.pos, self.vel


class EstimatedSensing(Controller):
    """Runs ``inner`` on estimated positions and velocities of the agents it does not drive.

    Args:
        inner: the wrapped controller.
        sigma: position noise standard deviation [m] (`EnvConfig.sensing_noise`).
        velocity: one of `VELOCITY_ESTIMATES` (`EnvConfig.velocity_estimate`).
        lidar_beams, lidar_range, max_neighbours: the sensors, for the wrapped controller's observation.
    """

    def __init__(
        self, inner: Controller, sigma: float, velocity: str, *, lidar_beams: int = 360,
        lidar_range: float = 6.0, max_neighbours: int = 10,
    ) -> None:
        if velocity not in VELOCITY_ESTIMATES:
            raise ValueError(f"velocity_estimate = {velocity!r}: expected one of {list(VELOCITY_ESTIMATES)}")
        if not (sigma >= 0.0 and np.isfinite(sigma)):
            raise ValueError(f"sensing_noise = {sigma!r}: expected a number >= 0")
        if inner.reads_tracks:
            raise ValueError("a policy reading 'full+memory' observations (the robot's exact tracks) cannot be "
                             "combined with sensing_noise or velocity_estimate: expected sensing_noise = 0 and "
                             "velocity_estimate = 'exact'")
        self.inner = inner
        self.observation = None
        self.sigma = float(sigma)
        self.velocity = velocity
        self.sensors = (int(lidar_beams), float(lidar_range), int(max_neighbours))
        self.kalman = ConstantVelocityKalman(self.sigma)
        self._last: np.ndarray | None = None  # [E, N, 2] last measurements (difference)
        self._seen: np.ndarray | None = None  # [E] step of the last measurement, -1: none
        self._estimate: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self, state: WorldState, envs: np.ndarray) -> None:
        self._clear(envs)
        self.inner.reset(state, envs)

    def load_episodes(self, state: WorldState, envs: np.ndarray, scenarios: Sequence[Any]) -> None:
        self._clear(envs)
        self.inner.load_episodes(state, envs, scenarios)

    def _clear(self, envs: np.ndarray) -> None:
        self.kalman.reset(envs)
        if self._seen is not None:
            self._seen[np.asarray(envs, dtype=np.int64)] = -1

    def estimates(self, state: WorldState) -> tuple[np.ndarray, np.ndarray]:
        """(positions, velocities) [E, N, 2] of every agent as this step's sensing gives them (measured
        once per step: a second call in the same step returns the same estimates)."""
        e, n = state.pos.shape[:2]
        step = state.step_count.astype(np.int64)
        if self._seen is None or self._seen.shape != (e,) or self._last.shape[1] != n:
            self._seen = np.full(e, -1, np.int64)
            self._last = state.pos.copy()
            self.kalman.pos = None
        if self._estimate is not None and (self._seen == step).all():
            return self._estimate
        fresh = (self._seen < 0) | (step < self._seen)
        if fresh.any():
            self.kalman.reset(np.flatnonzero(fresh))
        z = state.pos + position_noise(state, self.sigma) if self.sigma > 0.0 else state.pos.copy()
        if self.velocity == "kalman":
            pos, vel = self.kalman.update(z, state.dt)
            pos, vel = pos.copy(), vel.copy()
        elif self.velocity == "difference":
            gap = np.maximum(step - self._seen, 1)[:, None, None] * state.dt[:, None, None]
            vel = np.where(fresh[:, None, None], 0.0, (z - self._last) / gap)
            pos = z
        else:
            pos, vel = z, state.vel.copy()
        self._last = z
        self._seen = step.copy()
        self._estimate = (pos, vel)
        return pos, vel

    def act(self, state: WorldState, mask: np.ndarray, obs: np.ndarray | None) -> np.ndarray:
        pos, vel = self.estimates(state)
        own = mask[..., None]
        view_pos = np.where(own, state.pos, pos)
        view_vel = np.where(own, state.vel, vel)
        rel = view_pos[:, :, None, :] - view_pos[:, None, :, :]
        clearance = np.hypot(rel[..., 0], rel[..., 1]) - state.radius[:, :, None] - state.radius[:, None, :]
        pair = state.present[:, :, None] & state.present[:, None, :] & ~np.eye(state.num_agents, dtype=bool)
        view = dataclasses.replace(
            state, pos=view_pos, vel=view_vel, pair_clearance=np.where(pair, clearance, np.inf)
        )
        kind = self.inner.observation
        inner_obs = observe(view, mask, kind, *self.sensors) if kind else None
        return self.inner.act(view, mask, inner_obs)
