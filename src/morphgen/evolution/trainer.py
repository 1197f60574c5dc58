"""Algorithm 1, one generation at a time: schedule -> morphology -> rollouts -> optimiser and schedule -> run store.

Every random draw derives from the run seed and the generation number (episode seeds, the
schedule's draws) or lives in checkpointed state (the optimiser's sampler), so a run resumed
from any checkpoint, or extended, equals one run straight through.
"""

from __future__ import annotations

import hashlib
import json
import time
from typing import Any

import numpy as np

from morphgen import config as cfgmod
from morphgen import schedules
from morphgen.core import seeds as seedmod
from morphgen.core.renames import fingerprinted
from morphgen.errors import ConfigError, RunDirError, SimulationError
from morphgen.evolution.searcher import Searcher
from morphgen.rollout import EpisodeBatch, backends
from morphgen.store import CHECKPOINT, TABLE, RunStore, tail_of
from morphgen.store.generalists import GeneralistSet


def fingerprint(cfg: cfgmod.RunConfig) -> str:
    """SHA-256 of everything in a config that decides the run's numbers (not its length, where it runs,
    or what kernels and engine compute it: the kernel record's, checked on resume)."""
    data = cfg.to_dict()
    data.pop("generations")
    for key in cfgmod.PLACEMENT:
        data["rollout"].pop(key)
    for key in cfgmod.ENGINE:  # the kernel record's (``training._pinned_record``)
        data["rollout"].pop(key, None)
    if "body" in data:
        data["body"] = {"sha256": data["body"]["sha256"]}  # where the body file is read from is no setting
    return hashlib.sha256(json.dumps(fingerprinted(data), sort_keys=True, default=repr).encode()).hexdigest()


class Trainer:
    """The state of one run between generations."""

    def __init__(self, cfg: cfgmod.RunConfig, store: RunStore, backend: backends.Backend):
        self.cfg, self.store, self.backend = cfg, store, backend
        self.task = cfg.spaced
        self.controller = cfg.network
        self.validation = self.task.validation_set()
        self._validation_bodies = self.task.full(self.validation)
        self.schedule = schedules.for_task(cfg.schedule.name, self.task, self.validation, cfg.schedule.settings)
        opt = cfg.optimizer
        opt_seed = int(seedmod.stream(cfg.seed, seedmod.OPTIMIZER).generate_state(1)[0])
        self.optimizer = Searcher(
            opt.name,
            self.controller.n_weights,
            popsize=opt.popsize,
            stdev_init=opt.stdev_init,
            center_init=opt.center_init,
            seed=opt_seed,
            options=opt.options,
        )
        self.generation = 0
        self.generalists = GeneralistSet()

    def _batch(self, morphologies: np.ndarray, weights: np.ndarray, seeds: np.ndarray) -> EpisodeBatch:
        rollout = self.cfg.rollout
        return EpisodeBatch(
            self.cfg.task,
            self.controller,
            morphologies,
            weights,
            seeds,
            rollout.max_steps,
            self.cfg.env,
            engine=rollout.engine,
            device=rollout.device,
        )

    def validate(self, weights: np.ndarray, generation: int) -> tuple[np.ndarray, int]:
        """Scores of ``weights`` on every validation morphology at ``generation``, and the env-steps taken."""
        rollout, v = self.cfg.rollout, len(self.validation)
        shared = rollout.episode_seeds == "shared"
        seeds = seedmod.validation_seeds(rollout.validation_seeds, self.cfg.seed, generation, v, shared)
        res = self.backend.run(self._batch(self._validation_bodies, np.tile(weights, (v, 1)), seeds))
        return -self._finite(res.returns, generation, self.validation, "validation"), int(res.lengths.sum())

    def _finite(self, returns: np.ndarray, generation: int, points: np.ndarray, what: str) -> np.ndarray:
        """``returns``, if every one is a number; SimulationError naming the generation and the first
        body whose episode diverged otherwise (the optimiser would take NaN for a score)."""
        bad = np.flatnonzero(~np.isfinite(returns))
        if len(bad):
            rows = np.atleast_2d(points)  # the validation set's rows, or the population's one body
            body = self.task.describe(self.task.full(rows[min(bad[0], len(rows) - 1)]))
            raise SimulationError(
                f"generation {generation}: {len(bad)} of {len(returns)} {what} episodes returned no number "
                f"({float(returns[bad[0]])!r}, on the body {body}): the simulation diverged there; narrow the "
                "ranges that reach such bodies or the settings that make them unstable"
            )
        return returns

    def step(self) -> dict[str, Any]:
        """Run one generation of Algorithm 1, write its row (and G if it grew), and return the row."""
        i, start = self.generation, time.perf_counter()
        rng = np.random.default_rng(seedmod.stream(self.cfg.seed, seedmod.SCHEDULE, i))
        morphology = self.schedule.propose(i, rng)
        population, scores, steps = self._optimise(i, morphology)
        best = population[int(np.argmin(scores))]
        val_scores, val_steps = self.validate(best, i)
        f = float(val_scores.mean())
        grew = self.generalists.offer(i, f, best)
        if grew:
            self.store.write_generalists(self.generalists, self.controller.n_weights)
        self.schedule.observe(i, morphology, f, float(scores.min()), val_scores)
        self.generation += 1
        row = self._row(i, morphology, scores, val_scores, f, grew, steps + val_steps, time.perf_counter() - start)
        self.store.append_row(row)
        return row

    def _optimise(self, generation: int, morphology: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """One optimiser step with the population scored on ``morphology``: the population, its scores
        and the env-steps taken. EvoTorch calls ``rollouts`` from inside ``Searcher.step``."""
        shared = self.cfg.rollout.episode_seeds == "shared"
        body = self.task.full(morphology)
        steps = 0

        def rollouts(weights: np.ndarray) -> np.ndarray:
            nonlocal steps
            seeds = seedmod.episode_seeds(self.cfg.seed, seedmod.POPULATION, generation, len(weights), shared)
            res = self.backend.run(self._batch(np.tile(body, (len(weights), 1)), weights, seeds))
            steps += int(res.lengths.sum())
            return -self._finite(res.returns, generation, morphology, "population")

        population, scores = self.optimizer.step(rollouts)
        return population, scores, steps

    def _row(
        self,
        generation: int,
        morphology: np.ndarray,
        scores: np.ndarray,
        val_scores: np.ndarray,
        f: float,
        grew: bool,
        steps: int,
        wall: float,
    ) -> dict[str, Any]:
        """The generation's row of ``generations.csv``: morphgen's columns, then the schedule's own."""
        row: dict[str, Any] = {"generation": generation}
        row.update({f"m_{name}": float(val) for name, val in zip(self.task.param_names, morphology, strict=True)})
        row.update(
            {
                "pop_best": float(scores.min()),
                "pop_median": float(np.median(scores)),
                "f": f,
                "best_f": float(self.generalists.best_f),
                "g_grew": bool(grew),
                "env_steps": steps,
                "wall_s": wall,
            }
        )
        row.update({f"val_{k:02d}": float(s) for k, s in enumerate(val_scores)})
        row.update(self.schedule.columns(set(row), generation))
        return row

    def checkpoint(self) -> None:
        schedule = self.schedule.state()
        g = self.generalists.arrays(self.controller.n_weights)
        arrays = {f"opt/{k}": v for k, v in self.optimizer.state().items()}
        arrays["g_weights"] = g["weights"]
        meta = {
            "generation": self.generation,
            "config_sha256": fingerprint(self.cfg),
            "best_f": self.generalists.best_f if self.generalists else None,
            "g_generations": g["generation"].tolist(),
            "g_f": g["f"].tolist(),
            "schedule": schedule,
        }
        self.store.save_checkpoint(self.generation, arrays, meta)

    def restore(self) -> None:
        """Continue from the newest checkpoint (or from scratch if there is none)."""
        found = self.store.load_checkpoint()
        if found is None:
            rows = tail_of(self.store.path / TABLE).rows
            if rows > self.cfg.checkpoint_every:  # a checkpoint was made, and its manifest is gone
                raise RunDirError(
                    f"{self.store.path / CHECKPOINT} is missing, though {TABLE} holds {rows} generations and a "
                    f"checkpoint is made every {self.cfg.checkpoint_every}; the run cannot be resumed exactly "
                    "(restore the file, or start the run again with --force)"
                )
            self.store.keep_rows(0)
            return
        generation, arrays, meta = found
        if generation > self.cfg.generations:
            raise ConfigError(f"generations: the run already has {generation} generations; ask for at least that many")
        if meta.get("config_sha256") != fingerprint(self.cfg):
            raise RunDirError(
                f"{self.store.path}/config.json does not match the config its checkpoint was made with "
                "(it was edited); the run cannot be resumed from it"
            )
        self.store.keep_rows(generation)
        self.optimizer.load_state({k[4:]: v for k, v in arrays.items() if k.startswith("opt/")})
        self.schedule.load_state(meta["schedule"])
        self.generation = generation
        self.generalists = GeneralistSet.from_arrays(
            np.array(meta["g_generations"], dtype=np.int64), np.array(meta["g_f"]), arrays["g_weights"]
        )
        self.store.write_generalists(self.generalists, self.controller.n_weights)
