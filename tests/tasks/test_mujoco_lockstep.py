"""The MuJoCo tasks' lock-step path, through mujoco.batch and through a loop over each env's own
MjData: bit for bit what one env (and gymnasium) returns, either way."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from helpers import GYMNASIUM, MUJOCO

from morphgen import tasks
from morphgen.controller import Controller
from morphgen.errors import ConfigError
from morphgen.rollout import EnvPool, EpisodeBatch, run_batch
from morphgen.tasks.mujoco_lockstep import PHYSICS_VARIABLE, MujocoLockstep
from morphgen.tasks.stepping import OneByOne

ONE_ENDING = {"halfcheetah": "cap", "swimmer": "cap", "humanoid": "fall"}
"""Tasks whose test episodes all end one way: gymnasium's cheetah and swimmer never terminate, and
no humanoid stands for 120 steps without a trained controller."""

ONE_BY_ONE = {name: dataclasses.replace(tasks.get(name), name=f"{name}-one-by-one", lockstep=None) for name in MUJOCO}
"""The MuJoCo tasks stepped one env at a time, as before the lock-step path existed."""
globals().update({f"{name.upper()}_ONE_BY_ONE": task for name, task in ONE_BY_ONE.items()})  # entry points


@pytest.fixture(params=["batch", "loop"])
def physics(request, monkeypatch):
    """Each lock-step test on both physics paths (``auto`` picks one of them per task)."""
    monkeypatch.setenv(PHYSICS_VARIABLE, request.param)
    return request.param


def bits(a) -> bytes:
    """The bytes of an array: equal bits, so signs of zero and NaNs count."""
    return np.ascontiguousarray(a).tobytes()


def morphologies(task) -> np.ndarray:
    """The outer grid's corners, the default body and the training box's centre."""
    (lo1, hi1), (lo2, hi2) = (p.outer for p in task.varied)
    corners = [(lo1, lo2), (hi1, lo2), (lo1, hi2), (hi1, hi2)]
    centre = (task.train_low + task.train_high) / 2
    return task.full(np.array([*corners, task.defaults[:2], centre]))


def trace(stepper, task, morphs, env_kwargs, weights, seeds, cap):
    """Closed-loop episodes as ``run_batch`` runs them (finished ones swapped out of the running
    prefix); every step's observations, rewards and done flags, and each episode's length."""
    envs = [task.make_env(morphology=m, **env_kwargs) for m in morphs]
    stepping = stepper(envs)
    policy = Controller(task.obs_dim, task.act_dim).policy(weights)
    obs = policy.obs[:, 0]
    stepping.reset(seeds, obs)
    steps = [bits(obs)]
    episode, lengths, active, t = list(range(len(envs))), np.zeros(len(envs), dtype=int), len(envs), 0
    while active:
        rewards, done = stepping.step(policy.act(active), obs)
        t += 1
        steps.append(bits(obs[:active]) + bits(rewards) + bits(done))
        done = done | (t >= cap)
        for slot in np.flatnonzero(done)[::-1].tolist():
            lengths[episode[slot]] = t
            active -= 1
            if slot != active:
                stepping.swap(slot, active)
                policy.swap(slot, active)
                episode[slot] = episode[active]
    for env in envs:
        env.close()
    return steps, lengths


@pytest.mark.parametrize(
    ("name", "profile"),
    [(name, profile) for name in MUJOCO for profile in ("gymnasium", *tasks.get(name).profiles)],
)
def test_lockstep_equals_one_env_at_a_time_over_whole_episodes(name, profile, physics):
    task = tasks.get(name)
    morphs = np.repeat(morphologies(task), 2, axis=0)
    n, cap = len(morphs), 120
    weights = np.random.default_rng(7).normal(0, 1.0, (n, Controller(task.obs_dim, task.act_dim).n_weights))
    weights[::2] *= 0.02  # near-zero networks: bodies that stand to the cap; the others flail and fall
    env_kwargs = task.profile_env(profile)
    seeds = list(range(100, 100 + n))
    one, lengths = trace(OneByOne, task, morphs, env_kwargs, weights, seeds, cap)
    lock, lock_lengths = trace(MujocoLockstep, task, morphs, env_kwargs, weights, seeds, cap)
    assert len(one) == len(lock)
    for t, (a, b) in enumerate(zip(one, lock, strict=True)):
        assert a == b, f"{name} ({profile}) differs at step {t}"
    assert np.array_equal(lengths, lock_lengths)
    ends = {"fall": (lengths < cap).any(), "cap": (lengths == cap).any()}
    assert all(seen or ONE_ENDING.get(name, ending) != ending for ending, seen in ends.items()), lengths


@pytest.mark.parametrize("name", MUJOCO)
def test_lockstep_equals_gymnasium_at_the_default_morphology(name, physics):
    task = tasks.get(name)
    env_id, kwargs = GYMNASIUM[name]
    reference = gym.make(env_id, **kwargs).unwrapped
    lockstep = MujocoLockstep([task.make_env()])
    obs = np.zeros((1, task.obs_dim))
    lockstep.reset([5], obs)
    expected = reference.reset(seed=5)[0]
    assert bits(obs[0]) == bits(expected)
    actions = np.random.default_rng(1).uniform(-1, 1, (200, task.act_dim))
    for t, action in enumerate(actions):
        expected, reward, terminated, _, _ = reference.step(action)
        rewards, done = lockstep.step(action[None], obs)
        assert (bits(obs[0]), bits(rewards[0]), bool(done[0])) == (bits(expected), bits(reward), terminated), t
        if terminated:
            break
    reference.close()


def test_nan_actions_end_one_episode_as_one_env_does_and_leave_the_others_alone(physics):
    task = tasks.get("walker2d")
    morphs = task.train_set()[:4]
    results = []
    for stepper in (OneByOne, MujocoLockstep):
        envs = [task.make_env(morphology=m) for m in morphs]
        stepping = stepper(envs)
        obs = np.zeros((4, task.obs_dim))
        stepping.reset([0, 1, 2, 3], obs)
        steps = []
        for t in range(30):
            actions = np.full((4, task.act_dim), 0.3)
            if t == 3:
                actions[1] = np.nan  # MuJoCo resets that body and warns, in the batch as in one env
            steps.append(bits(obs) + bits(np.concatenate(stepping.step(actions, obs))))
        results.append(steps)
    assert results[0] == results[1]
    clean = []
    for stepper in (OneByOne, MujocoLockstep):
        envs = [task.make_env(morphology=m) for m in morphs[[0, 2, 3]]]
        stepping = stepper(envs)
        obs = np.zeros((3, task.obs_dim))
        stepping.reset([0, 2, 3], obs)
        clean.append([bits(stepping.step(np.full((3, task.act_dim), 0.3), obs)[0]) for _ in range(30)])
    assert clean[0] == clean[1]


@pytest.mark.parametrize("name", MUJOCO)
def test_run_batch_takes_the_lockstep_and_returns_what_one_env_at_a_time_returns(name, physics):
    task = tasks.get(name)
    one_name = f"{name}-one-by-one"
    if one_name not in tasks.names():
        tasks.register(one_name, f"{__name__}:{name.upper()}_ONE_BY_ONE")
    morphs = np.tile(task.validation_set()[::5], (2, 1))
    controller = Controller(task.obs_dim, task.act_dim)
    weights = np.random.default_rng(3).normal(0, 0.3, (len(morphs), controller.n_weights))
    pool = EnvPool()
    results = [
        run_batch(EpisodeBatch(task_name, controller, morphs, weights, np.arange(len(morphs)), 100), pool)
        for task_name in (name, one_name, name)  # the second lock-step batch reuses the pool's environments
    ]
    pool.close()
    assert bits(results[0].returns) == bits(results[1].returns) == bits(results[2].returns)
    assert bits(results[0].lengths) == bits(results[1].lengths)


def test_a_simulation_mujoco_fails_in_is_named_by_its_morphology(monkeypatch, physics):
    import mujoco
    from mujoco import batch as mjbatch

    task = tasks.get("ant")
    morphs = task.train_set()[[0, 5, 9]]
    lockstep = MujocoLockstep([task.make_env(morphology=m) for m in morphs])
    obs = np.zeros((3, task.obs_dim))
    lockstep.reset([0, 1, 2], obs)
    lockstep.swap(0, 2)  # slot 0 now runs simulation 2, the body of morphs[2]

    def fails(self, ids=None, nstep=1, stage=0):
        raise mjbatch.SimulationError(np.array([2]), "mj_stackAlloc: out of memory")

    def fails_alone(model, data, nstep=1):
        raise mujoco.FatalError("mj_stackAlloc: out of memory")

    monkeypatch.setattr(mjbatch.Batch, "step", fails)
    monkeypatch.setattr(mujoco, "mj_step", fails_alone)  # the loop steps slot 0, simulation 2, first
    body = ", ".join(f"{name} {v:g}" for name, v in zip(task.param_names, morphs[2], strict=True))
    with pytest.raises(RuntimeError, match=rf"failed stepping the bodies at morphologies \({body}\): .*out of memory"):
        lockstep.step(np.zeros((3, task.act_dim)), obs)


def test_the_physics_path_is_chosen_per_task_and_a_bad_choice_is_named(monkeypatch):
    from morphgen.tasks import mujoco_lockstep

    monkeypatch.delenv(PHYSICS_VARIABLE, raising=False)
    assert mujoco_lockstep.physics(contact=True) == "loop" and mujoco_lockstep.physics(contact=False) == "batch"
    monkeypatch.setenv(PHYSICS_VARIABLE, "batch")
    assert mujoco_lockstep.physics(contact=True) == "batch"
    monkeypatch.setenv(PHYSICS_VARIABLE, "gpu")
    with pytest.raises(ConfigError, match=f"{PHYSICS_VARIABLE} must be one of auto, batch, loop, got 'gpu'"):
        MujocoLockstep([tasks.get("ant").make_env()])
