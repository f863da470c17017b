"""PPO with the update on a second core: ``overlap = true`` in a training config.

rsl-rl's loop collects a rollout, then updates on it, one after the other, on one core. With
``overlap``, a learner process holds the algorithm (actor, critic, optimizer, learning rate, its own
random stream) and updates on rollout ``i`` while this process collects rollout ``i + 1`` with the
weights from before that update: every rollout after the first two is collected with the weights one
update behind the newest (the first two with the start weights). PPO's ratio, clipping and adaptive
learning rate are taken against the weights the update starts from (the rollout's log-probabilities
recomputed with them, `_proximal`), so that each update measures its own step as in the serial loop;
the advantages are the acting critic's. The runs are not the serial loop's bit for bit, but they are
deterministic and resume exactly (a checkpoint waits for the update in flight and holds both sets of
weights).

Every callback of the loop (the curriculum's, the step budget's) and every checkpoint see the same
things as in the serial loop, with one difference: what an iteration's callbacks read from
``runner.alg`` is the acting weights, one update behind. A log line reports the losses of the update
that finished during that iteration (the previous rollout's).
"""

from __future__ import annotations

import contextlib
import copy
import io
import multiprocessing as mp
import os
import time
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

__all__ = ["LEARNER_SEED", "PRELOAD", "LearnerProcess", "overlap_runner_class"]

LEARNER_SEED = 0x0E71
"""Mixed with the run's seed for the learner process's random stream (the mini-batch shuffles)."""


def _to_numpy(value: Any) -> Any:
    """Plain arrays for the pipe (tensors, TensorDicts, tuples and dicts of them)."""
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().numpy().copy()
    if isinstance(value, TensorDict):
        return {"__tensordict__": {k: _to_numpy(v) for k, v in value.items()}, "batch": list(value.batch_size)}
    if isinstance(value, tuple):
        return tuple(_to_numpy(v) for v in value)
    if isinstance(value, dict):
        return {k: _to_numpy(v) for k, v in value.items()}
    return value


def _to_torch(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return torch.from_numpy(value)
    if isinstance(value, dict) and "__tensordict__" in value:
        return TensorDict({k: _to_torch(v) for k, v in value["__tensordict__"].items()}, batch_size=value["batch"])
    if isinstance(value, tuple):
        return tuple(_to_torch(v) for v in value)
    if isinstance(value, dict):
        return {k: _to_torch(v) for k, v in value.items()}
    return value


def _rollout(storage: Any) -> dict[str, Any]:
    """The rollout storage's arrays after ``compute_returns`` (everything an update reads)."""
    keep = {}
    for name, value in vars(storage).items():
        if isinstance(value, (torch.Tensor, TensorDict)) or (
                isinstance(value, tuple) and value and all(isinstance(v, torch.Tensor) for v in value)):
            keep[name] = value
    return _to_numpy(keep)


class _Shape:
    """What rsl-rl's algorithm constructor asks of an environment."""

    def __init__(self, num_envs: int, num_actions: int) -> None:
        self.num_envs = num_envs
        self.num_actions = num_actions


def _serve(conn: Any, cfg: dict, obs: dict, num_envs: int, num_actions: int) -> None:
    """The learner process: build the algorithm, then answer ``load``, ``update``, ``state``, ``close``."""
    from rsl_rl.utils import resolve_callable

    from marl_evo.threads import limit_threads

    limit_threads(1)
    with contextlib.redirect_stdout(io.StringIO()):
        alg_class = resolve_callable(cfg["algorithm"]["class_name"])
        alg = alg_class.construct_algorithm(_to_torch(obs), _Shape(num_envs, num_actions), cfg, "cpu")
    alg.train_mode()
    while True:
        kind, *args = conn.recv()
        if kind == "load":
            state, rng, lr = args
            alg.load(_to_torch(state), None, True)
            alg.learning_rate = lr
            for group in alg.optimizer.param_groups:
                group["lr"] = lr
            torch.set_rng_state(torch.from_numpy(rng))
            conn.send(("ok",))
        elif kind == "update":
            for name, value in _to_torch(args[0]).items():
                setattr(alg.storage, name, value)
            alg.storage.step = alg.storage.num_transitions_per_env
            start = time.perf_counter()
            _proximal(alg)
            loss, stats = alg.update()
            seconds = time.perf_counter() - start
            weights = {"actor": alg.actor.state_dict(), "critic": alg.critic.state_dict()}
            conn.send(("done", _to_numpy(weights), loss, stats, alg.learning_rate, seconds))
        elif kind == "state":
            conn.send(("state", _to_numpy(alg.save()), torch.get_rng_state().numpy().copy(), alg.learning_rate))
        elif kind == "close":
            conn.send(("closed",))
            return


def _proximal(alg: Any) -> None:
    """The rollout's log-probabilities and distribution parameters recomputed with the weights the update
    starts from: PPO's ratio, clipping and adaptive learning rate then measure the update's own step, as
    in the serial loop (against the acting weights, one update older, the KL would count the previous
    update's step too and hold the learning rate at its floor)."""
    st = alg.storage
    steps, envs = st.actions.shape[:2]
    with torch.no_grad():
        alg.actor(st.observations.flatten(0, 1), stochastic_output=True)
        log_prob = alg.actor.get_output_log_prob(st.actions.flatten(0, 1))
        params = alg.actor.output_distribution_params
    st.actions_log_prob = log_prob.reshape(steps, envs, 1)
    st.distribution_params = tuple(p.reshape(steps, envs, *p.shape[1:]) for p in params)


PRELOAD = ["marl_evo.evaluation.plan", "marl_evo.policies.rsl_models", "rsl_rl.algorithms"]
"""What the fork server imports once (as `marl_evo.executors.process_pool`'s, whichever starts it first):
a learner then starts in a fraction of a second instead of the seconds of a fresh interpreter's imports."""


class LearnerProcess:
    """The PPO update in a worker process, forked from a fork server (a fresh, single-threaded
    interpreter: safe next to torch's threads) or spawned where there is none; one torch thread."""

    def __init__(self, cfg: dict, obs: TensorDict, num_envs: int, num_actions: int) -> None:
        if "forkserver" in mp.get_all_start_methods():
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload(PRELOAD)
        else:  # pragma: no cover - platforms without a fork server
            ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, cfg, _to_numpy(obs), num_envs, num_actions),
                                 daemon=True, name="marl-evo-learner")
        self._proc.start()
        child.close()

    def _ask(self, *message: Any) -> tuple:
        self._conn.send(message)
        return self._receive()

    def _receive(self) -> tuple:
        try:
            answer = self._conn.recv()
        except EOFError as exc:
            raise RuntimeError(f"the learner process ended (exit code {self._proc.exitcode})") from exc
        return answer

    def load(self, alg_state: dict, rng: torch.Tensor, learning_rate: float) -> None:
        """Set the learner's algorithm state (weights, optimizer), random stream and learning rate."""
        self._ask("load", _to_numpy(alg_state), rng.numpy().copy(), float(learning_rate))

    def start_update(self, rollout: dict) -> None:
        self._conn.send(("update", rollout))

    def finish_update(self) -> tuple[dict, dict, dict, float, float]:
        """(weights, loss dict, stats dict, learning rate, seconds) of the update in flight."""
        _, weights, loss, stats, lr, seconds = self._receive()
        return _to_torch(weights), loss, stats, lr, seconds

    def state(self) -> tuple[dict, torch.Tensor, float]:
        """(the algorithm's ``save()``, the random stream, the learning rate); no update in flight."""
        _, state, rng, lr = self._ask("state")
        return _to_torch(state), torch.from_numpy(rng), lr

    def close(self) -> None:
        if self._proc.is_alive():
            with contextlib.suppress(Exception):
                self._ask("close")
            self._proc.join(timeout=10)
        if self._proc.is_alive():  # pragma: no cover - a learner that does not answer
            self._proc.kill()
        self._conn.close()


class _Behaviour:
    """The checkpointed part of an overlapped run beside the algorithm's own: the acting weights (one
    update behind the saved ones) and the learner's random stream."""

    def __init__(self, runner: Any) -> None:
        self.runner = runner

    def state_dict(self) -> dict:
        return self.runner._saved_overlap or {}

    def load_state_dict(self, state: dict) -> None:
        if state and set(state) != {"actor", "critic", "rng"}:
            raise ValueError(f"overlap state has keys {sorted(state)}; expected ['actor', 'critic', 'rng']")
        self.runner._restored_overlap = dict(state) if state else None


_OVERLAP_RUNNER: type | None = None


def overlap_runner_class() -> type:
    """The project's runner (`marl_evo.training.checkpoint.runner_class`) with the overlapped loop (built
    on first use, as that one)."""
    global _OVERLAP_RUNNER
    if _OVERLAP_RUNNER is not None:
        return _OVERLAP_RUNNER
    from rsl_rl.utils import find_nonfinite, raise_if_nonfinite

    from marl_evo.training.checkpoint import runner_class

    base = runner_class()

    class OverlapRunner(base):
        """rsl-rl's on-policy loop with the update in a learner process (module docstring)."""

        def __init__(self, env: Any, train_cfg: dict, log_dir: str | None = None, device: str = "cpu") -> None:
            if device != "cpu":
                raise ValueError(f"overlap = true runs on the CPU; device = {device!r}")
            super().__init__(env, train_cfg, log_dir=log_dir, device=device)
            self._learner_cfg = copy.deepcopy(self.cfg)
            self._learner: LearnerProcess | None = None
            self._in_flight = False
            self._ready: tuple | None = None  # the newest weights, taken at the next rollout's end
            self._last = ({}, {})
            self._saved_overlap: dict | None = None
            self._restored_overlap: dict | None = None
            self.add_state("overlap", _Behaviour(self))

        # -------------------------------------------------------------- the learner
        def _acting(self) -> dict:
            return {"actor": copy.deepcopy(self.alg.actor.state_dict()),
                    "critic": copy.deepcopy(self.alg.critic.state_dict())}

        def _set_acting(self, weights: dict) -> None:
            self.alg.actor.load_state_dict(weights["actor"])
            self.alg.critic.load_state_dict(weights["critic"])

        def _start_learner(self) -> None:
            if self._learner is not None:
                return
            obs = self.env.get_observations()
            self._learner = LearnerProcess(self._learner_cfg, obs, int(self.env.num_envs), int(self.env.num_actions))
            restored, self._restored_overlap = self._restored_overlap, None
            if restored is not None:  # resumed: the checkpoint's weights are the learner's; act one behind
                rng = torch.as_tensor(restored["rng"], dtype=torch.uint8)
                self._ready = (self._acting(), self._last[0], self._last[1], self.alg.learning_rate)
                acting = {"actor": restored["actor"], "critic": restored["critic"]}
            else:
                gen = torch.Generator().manual_seed(int(self._learner_cfg.get("seed", 0)) * 65_537 + LEARNER_SEED)
                rng = gen.get_state()
                acting = None
            self._learner.load(self.alg.save(), rng, self.alg.learning_rate)
            if acting is not None:
                self._set_acting({k: {n: torch.as_tensor(v) for n, v in w.items()} for k, w in acting.items()})

        def wait_update(self) -> float:
            """Wait for the update in flight (if any) and keep its weights for the next rollout; the seconds
            waited (a benchmark's timed region ends here)."""
            if not self._in_flight:
                return 0.0
            start = time.perf_counter()
            weights, loss, stats, lr, _ = self._learner.finish_update()
            self._in_flight = False
            self._ready = (weights, loss, stats, lr)
            return time.perf_counter() - start

        def _drain_for_save(self) -> tuple[dict, dict]:
            """The learner's full state with nothing in flight, and the acting weights."""
            self.wait_update()
            state, rng, _ = self._learner.state()
            acting = self._acting()
            self._saved_overlap = {"actor": acting["actor"], "critic": acting["critic"], "rng": rng}
            return state, acting

        def save(self, path: str, infos: dict | None = None) -> None:
            if self._learner is None:  # nothing learnt yet in this process
                self._saved_overlap = None
                return super().save(path, infos)
            state, acting = self._drain_for_save()
            self.alg.load(state, None, True)  # the newest weights and the optimizer go into the checkpoint
            try:
                super().save(path, infos)
            finally:
                self._set_acting(acting)
                self._saved_overlap = None

        def close_learner(self) -> None:
            """End the learner process (a run ends; an update in flight is dropped)."""
            if self._learner is not None:
                self._learner.close()
                self._learner = None
                self._in_flight = False

        # -------------------------------------------------------------- the loop
        def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
            self._start_learner()
            obs = self.env.get_observations().to(self.device)
            self.alg.train_mode()
            self.logger.init_logging_writer()
            start_it = 0 if self.current_learning_iteration is None else self.current_learning_iteration + 1
            total_it = start_it + num_learning_iterations
            try:
                for it in range(start_it, total_it):
                    start = time.time()
                    with torch.inference_mode():
                        nonfinite: dict[str, torch.Tensor] = {}
                        for _ in range(self.cfg["num_steps_per_env"]):
                            actions = self.alg.act(obs)
                            obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
                            if self.cfg.get("check_for_nan", True):
                                for source, flag in find_nonfinite(obs, rewards, dones, extras).items():
                                    nonfinite[source] = nonfinite[source] | flag if source in nonfinite else flag
                            obs, rewards, dones = (obs.to(self.device), rewards.to(self.device), dones.to(self.device))
                            step_dict = self.alg.process_env_step(obs, rewards, dones, extras)
                            self.logger.process_env_step(dones, extras, step_dict)
                        raise_if_nonfinite(nonfinite)
                        self.alg.compute_returns(obs)
                    rollout = _rollout(self.alg.storage)
                    self.alg.storage.clear()
                    collect_time = time.time() - start
                    start = time.time()
                    self.wait_update()
                    if self._ready is not None:  # the next rollout acts with the newest weights
                        weights, loss, stats, lr = self._ready
                        self._set_acting(weights)
                        self.alg.learning_rate = lr
                        self._last = (loss, stats)
                        self._ready = None
                    self._learner.start_update(rollout)
                    self._in_flight = True
                    learn_time = time.time() - start
                    self.current_learning_iteration = it
                    loss_dict, stats_dict = self._last
                    for callback in self.iteration_callbacks:
                        callback(self, it, loss_dict, stats_dict)
                    self.logger.log(it=it, start_it=start_it, total_it=total_it, collect_time=collect_time,
                                    learn_time=learn_time, loss_dict=loss_dict, stats_dict=stats_dict)
                    if self.logger.writer is not None and it % self.cfg["save_interval"] == 0:
                        self.save(os.path.join(self.logger.log_dir, f"model_{it}.pt"))
                if self.logger.writer is not None and self.current_learning_iteration is not None:
                    self.save(os.path.join(self.logger.log_dir, f"model_{self.current_learning_iteration}.pt"))
            except BaseException:
                self.logger.abort_logging_writer()
                raise
            self.logger.stop_logging_writer()

    _OVERLAP_RUNNER = OverlapRunner
    return OverlapRunner
