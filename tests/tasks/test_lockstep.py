"""Bipedal's lock-step path: bit for bit what one env (and gymnasium) returns; its lidar is Box2D's."""

import dataclasses
import itertools

import Box2D
import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from gymnasium.envs.box2d import bipedal_walker as gbw

import morphgen
from morphgen import tasks
from morphgen.controller import Controller
from morphgen.rollout import EnvPool, EpisodeBatch, backends, run_batch
from morphgen.tasks import bipedal_lockstep, edge_raycast
from morphgen.tasks.stepping import OneByOne
from morphgen.testing import side_by_side

TASK = tasks.get("bipedal")
ONE_BY_ONE = dataclasses.replace(TASK, name="bipedal-one-by-one", lockstep=None)
"""Bipedal stepped one env at a time, as before the lock-step path existed."""


def bits(a) -> bytes:
    """The bytes of an array: equal bits, so signs of zero and NaNs count."""
    return np.ascontiguousarray(a).tobytes()


def outer_corners() -> list[tuple[float, float]]:
    (lo1, hi1), (lo2, hi2) = (p.outer for p in TASK.varied)
    return [(lo1, lo2), (hi1, lo2), (lo1, hi2), (hi1, hi2)]


@pytest.fixture(scope="module")
def one_by_one():
    if "bipedal-one-by-one" not in tasks.names():
        tasks.register("bipedal-one-by-one", f"{__name__}:ONE_BY_ONE")
    return "bipedal-one-by-one"


def mixed_weights(k: int, seed: int) -> np.ndarray:
    """k bipedal networks from still (long episodes) to wild (early falls)."""
    n_weights = Controller(TASK.obs_dim, TASK.act_dim).n_weights
    return np.random.default_rng(seed).normal(size=(k, n_weights)) * np.resize([0.05, 0.2, 1.0], k)[:, None]


def lockstep_against(reference, morphs) -> list[int]:
    """``reference`` and a BipedalLockstep side by side, driven by mixed networks: each episode's last step."""
    controller = Controller(TASK.obs_dim, TASK.act_dim)
    weights = mixed_weights(len(morphs), 0)

    def act(episodes, obs):
        policy = controller.policy(weights[episodes])
        policy.obs[:, 0] = obs
        return policy.act(len(episodes)).copy()

    batched = bipedal_lockstep.BipedalLockstep([TASK.make_env(m) for m in morphs])
    return list(side_by_side(reference, batched, range(len(morphs)), TASK.obs_dim, act).values())


def test_lockstep_equals_single_envs_over_full_episodes_at_the_outer_corners():
    morphs = outer_corners() * 3 + [tuple(TASK.defaults[:2])] * 3
    ends = lockstep_against(OneByOne([TASK.make_env(m) for m in morphs]), morphs)
    assert len(set(ends)) >= 8, f"episodes should end at different steps, got {sorted(ends)}"
    assert max(ends) == 1000


class _GymnasiumV3:
    """gymnasium's own BipedalWalker-v3 envs behind the Stepper interface."""

    def __init__(self, k):
        self.loop = OneByOne([gym.make("BipedalWalker-v3").unwrapped for _ in range(k)])

    def reset(self, seeds, obs):
        self.loop.reset(seeds, obs)

    def step(self, actions, obs):
        return self.loop.step(np.asarray(actions, dtype=np.float64), obs)

    def swap(self, a, b):
        self.loop.swap(a, b)


def test_lockstep_equals_gymnasium_bipedal_walker_v3_at_the_default_morphology():
    morphs = [tuple(TASK.defaults)] * 9
    ends = lockstep_against(_GymnasiumV3(len(morphs)), morphs)
    assert len(set(ends)) >= 3


@pytest.mark.parametrize("env_kwargs", [{}, {"hip_offset": "authors"}])
def test_run_batch_with_the_lockstep_equals_one_env_at_a_time(one_by_one, env_kwargs):
    controller = Controller(TASK.obs_dim, TASK.act_dim)
    morphs = np.array(outer_corners() * 2 + [tuple(m) for m in TASK.validation_set()[::5]])
    weights = mixed_weights(len(morphs), 3)
    seeds = np.arange(len(morphs)) + 40
    ours = run_batch(EpisodeBatch("bipedal", controller, morphs, weights, seeds, 400, env_kwargs), EnvPool())
    ref = run_batch(EpisodeBatch(one_by_one, controller, morphs, weights, seeds, 400, env_kwargs), EnvPool())
    assert bits(ours.returns) == bits(ref.returns) and bits(ours.lengths) == bits(ref.lengths)
    assert len(set(ours.lengths.tolist())) > 3


@pytest.mark.slow
def test_training_run_is_unchanged_by_the_lockstep(tmp_path, one_by_one):
    config = {
        "seed": 11,
        "generations": 3,
        "schedule": {"name": "uniform"},
        "optimizer": {"popsize": 6},
        "rollout": {"backend": "serial", "max_steps": 120},
    }
    morphgen.train({"task": "bipedal", **config}, out=tmp_path / "lockstep", progress=False)
    morphgen.train({"task": one_by_one, **config}, out=tmp_path / "one", progress=False)
    a, b = (pd.read_csv(tmp_path / name / "generations.csv").drop(columns=["wall_s"]) for name in ("lockstep", "one"))
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    centres = [np.load(tmp_path / name / "generalists.npz")["weights"] for name in ("lockstep", "one")]
    assert bits(centres[0]) == bits(centres[1])


def test_walkers_past_the_terrains_end_or_behind_its_start_end_as_one_env_does():
    envs_ref, envs_ours = ([TASK.make_env() for _ in range(3)] for _ in range(2))
    reference, batched = OneByOne(envs_ref), bipedal_lockstep.BipedalLockstep(envs_ours)
    obs_ref, obs_ours = np.zeros((3, 24)), np.zeros((3, 24))
    reference.reset(range(3), obs_ref)
    batched.reset(range(3), obs_ours)
    end = (gbw.TERRAIN_LENGTH - gbw.TERRAIN_GRASS) * gbw.TERRAIN_STEP
    for envs in (envs_ref, envs_ours):
        for env, x in zip(envs, (end + 0.1, -0.2), strict=False):  # move the whole walker, lifted a little
            j = min(max(int(x // gbw.TERRAIN_STEP), 0), gbw.TERRAIN_LENGTH - 1)
            shift = (x - env.hull.position[0], env.terrain_y[j] - gbw.TERRAIN_HEIGHT + 0.3)
            for body in [env.hull, *env.legs]:
                body.position = (body.position[0] + shift[0], body.position[1] + shift[1])
    actions = np.zeros((3, 4))
    r_ref, d_ref = reference.step(actions, obs_ref)
    r_ours, d_ours = batched.step(actions, obs_ours)
    assert bits(obs_ref) == bits(obs_ours) and bits(r_ref) == bits(r_ours) and bits(d_ref) == bits(d_ours)
    assert d_ours.tolist() == [True, True, False] and r_ours[0] != -100 and r_ours[1] == -100


def test_hardcore_walkers_take_the_single_env_path():
    morphs = outer_corners()
    reference = OneByOne([TASK.make_env(m, hardcore=True) for m in morphs])
    batched = bipedal_lockstep.BipedalLockstep([TASK.make_env(m, hardcore=True) for m in morphs])
    side_by_side(reference, batched, range(4), TASK.obs_dim, lambda episodes, _: np.full((len(episodes), 4), 0.3), 30)


def test_fast_terrain_is_gymnasiums():
    ours, theirs = TASK.make_env(), gym.make("BipedalWalker-v3").unwrapped
    for seed in range(60):
        ours.reset(seed=seed)
        theirs.reset(seed=seed)
        assert ours.terrain_x == theirs.terrain_x and ours.terrain_y == theirs.terrain_y
        assert ours.terrain_poly == theirs.terrain_poly and ours.cloud_poly == theirs.cloud_poly
        assert ours.np_random.bit_generator.state == theirs.np_random.bit_generator.state
        for a, b in zip(ours.terrain, theirs.terrain, strict=True):
            fa, fb = a.fixtures[0], b.fixtures[0]
            assert fa.shape.vertices == fb.shape.vertices and a.color1 == b.color1
            assert (fa.friction, fa.filterData.categoryBits) == (fb.friction, fb.filterData.categoryBits)
            assert a.type == b.type


# --- the lidar: edge_raycast against Box2D's own ray cast ------------------------------------------------


class _Nearest(Box2D.b2.rayCastCallback):
    """BipedalWalker's lidar callback: the last (so smallest) fraction on a fixture with category bit 1."""

    def ReportFixture(self, fixture, point, normal, fraction):
        if (fixture.filterData.categoryBits & 1) == 0:
            return -1
        self.fraction = fraction
        return fraction


def box2d_fractions(world, rays) -> np.ndarray:
    out = []
    for x1, y1, x2, y2 in rays:
        callback = _Nearest()
        callback.fraction = 1.0
        world.RayCast(callback, (x1, y1), (x2, y2))
        out.append(callback.fraction)
    return np.array(out, dtype=np.float32)


def our_fractions(rays, edges: np.ndarray) -> np.ndarray:
    """Every ray against every edge (no window)."""
    r = np.asarray(rays, dtype=np.float64).astype(np.float32).T[:, :, None]
    p1, p2 = edge_raycast.to_static_frame(r[0:2]), edge_raycast.to_static_frame(r[2:4])
    e = edges.T[:, None, :]
    hits = edge_raycast.hit_fractions(p1, p2, e, edge_raycast.numerators(p1, e))
    return np.minimum(hits.min(axis=-1), np.float32(1.0))


def edge_world(xs, ys):
    """A world of static edge bodies along the polyline (xs, ys), built as gymnasium builds terrain."""
    world = Box2D.b2World()
    fd = Box2D.b2.fixtureDef(shape=Box2D.b2.edgeShape(vertices=[(0, 0), (1, 1)]), categoryBits=0x0001)
    for i in range(len(xs) - 1):
        fd.shape.vertices = [(xs[i], ys[i]), (xs[i + 1], ys[i + 1])]
        world.CreateStaticBody(fixtures=fd)
    return world


def adversarial_rays(xs, ys, rng) -> list[tuple[float, float, float, float]]:
    """Rays that end on, pass through or graze vertices, run along edges, start at terrain ends or miss."""
    rays = []
    vx, vy = np.asarray(xs, dtype=np.float32).tolist(), np.asarray(ys, dtype=np.float32).tolist()
    for i in range(len(vx)):
        for dx, dy in ((0.0, 3.0), (-2.0, 2.5), (-5.2, 1.2), (1e-6, 2.0)):
            x1, y1 = vx[i] + dx, vy[i] + dy
            rays.append((x1, y1, vx[i], vy[i]))  # ends exactly on the vertex
            rays.append((x1, y1, vx[i] + (vx[i] - x1), vy[i] + (vy[i] - y1)))  # through it
            nudge = float(np.spacing(np.float32(abs(vx[i]) + 1)))
            rays.append((x1, y1, vx[i] + nudge, vy[i]))  # one float32 step beside it
        if i + 1 < len(vx):
            ex, ey = vx[i + 1] - vx[i], vy[i + 1] - vy[i]
            rays.append((vx[i] - ex, vy[i] - ey, vx[i + 1] + ex, vy[i + 1] + ey))  # along the edge
            rays.append((vx[i] - ex, vy[i] - ey + 0.01, vx[i + 1] + ex, vy[i + 1] + ey + 0.01))  # parallel
            rays.append((vx[i], vy[i] + 4.0, vx[i], vy[i] - 4.0))  # vertical through a vertex
            mid = (vx[i] + vx[i + 1]) / 2
            rays.append((mid, vy[i] + 3.0, mid + 4.0, vy[i] + 2.9))  # above everything nearby
    rays += [(vx[0] - 3.0, vy[0] + 1.0, vx[0] - 0.5, vy[0] - 2.0), (vx[-1] + 0.5, vy[-1] + 1, vx[-1] + 5, vy[-1] - 5)]
    lo, hi = min(vx) - 2, max(vx) + 2
    for _ in range(3000):
        x1, y1 = rng.uniform(lo, hi), rng.uniform(min(vy) - 1, max(vy) + 6)
        angle, length = rng.uniform(0, 2 * np.pi), rng.uniform(0.1, 8)
        rays.append((x1, y1, x1 + length * np.cos(angle), y1 + length * np.sin(angle)))
    return rays


def assert_lidar_equal(ours: np.ndarray, theirs: np.ndarray) -> None:
    zero = ours == 0  # t = 0: Box2D's sign of zero is its tree order's; the walker asks Box2D for these
    assert np.array_equal(theirs[zero], ours[zero])
    ours, theirs = ours[~zero], theirs[~zero]
    mismatch = np.flatnonzero(ours.view(np.uint32) != theirs.view(np.uint32))
    assert mismatch.size == 0, f"{mismatch.size} rays differ, e.g. {ours[mismatch[:3]]} vs {theirs[mismatch[:3]]}"


def test_lidar_equals_box2d_on_real_terrain_and_adversarial_rays():
    env = TASK.make_env()
    rng = np.random.default_rng(5)
    for seed in (0, 1):
        env.reset(seed=seed)
        rays = adversarial_rays(env.terrain_x, env.terrain_y, rng)
        ours = our_fractions(rays, edge_raycast.polyline_edges(np.array(env.terrain_x), np.array(env.terrain_y)))
        assert_lidar_equal(ours, box2d_fractions(env.world, rays))
        assert (ours < 1).mean() > 0.3 and (ours == 1).mean() > 0.05


@pytest.mark.parametrize(
    "xs, ys",
    [
        ([0, 1, 1, 2, 2, 2.5, 3], [0, 0, 1, 1, -1, 0.5, 0.5]),  # vertical edges, a zero-length one
        ([0, 2, 1, 3, 0.5, 4], [0, 1, 2, 1.5, 0.2, 0.3]),  # overhangs: a ray crosses many edges
        ([-1e-3, 1e-3, 0.5, 0.5 + 1e-7], [0, 1e-7, -0.25, -0.25]),  # tiny and nearly flat edges
    ],
)
def test_lidar_equals_box2d_on_awkward_polylines(xs, ys):
    rays = adversarial_rays(xs, ys, np.random.default_rng(len(xs)))
    ours = our_fractions(rays, edge_raycast.polyline_edges(np.array(xs, float), np.array(ys, float)))
    assert_lidar_equal(ours, box2d_fractions(edge_world(xs, ys), rays))


def test_walker_lidar_equals_box2d_wherever_the_hull_is():
    """The windowed lidar of the lock step (hull anywhere on, before or past the terrain) is Box2D's."""
    envs = [TASK.make_env() for _ in range(3)]
    stepper = bipedal_lockstep.BipedalLockstep(envs)
    stepper.reset(range(3), np.zeros((3, 24)))
    rng = np.random.default_rng(9)
    step = gbw.TERRAIN_STEP
    end = (gbw.TERRAIN_LENGTH - 1) * step
    xs = list(np.float32(np.arange(-3, gbw.TERRAIN_LENGTH + 3) * step))  # exactly above vertices
    xs += [*rng.uniform(-3, end + 3, 300), -20.0, end + 20.0]
    positions = []
    for x in xs:
        j = min(max(int(x // step), 0), gbw.TERRAIN_LENGTH - 1)
        for height in (0.3, 1.5, rng.uniform(0.05, 5.5)):
            positions.append((float(x), envs[0].terrain_y[j] + height))
    for start in range(0, len(positions), 3):
        batch = positions[start : start + 3]
        for env, (x, y) in zip(envs, batch, strict=False):
            env.hull.position = (x, y)
        ours = stepper._lidar(np.array([tuple(env.hull.position) for env in envs[: len(batch)]]))
        theirs = np.array([env.box2d_lidar() for env in envs[: len(batch)]], dtype=np.float32)
        assert bits(ours) == bits(theirs), f"hull at {batch}"


def test_rays_the_pass_cannot_settle_are_cast_by_box2d():
    env = TASK.make_env()
    stepper = bipedal_lockstep.BipedalLockstep([env])
    stepper.reset([0], np.zeros((1, 24)))

    def lidar_at(x, y):
        env.hull.position = (float(x), float(y))
        return stepper._lidar(np.array([tuple(env.hull.position)]))[0]

    j = 30  # every ray starts on a vertex: hits at t = 0
    ours = lidar_at(np.float32(env.terrain_x[j]), np.float32(env.terrain_y[j]))
    assert (ours == 0).any() and bits(ours) == bits(np.array(env.box2d_lidar(), dtype=np.float32))
    for x, y in ((np.nan, 5.0), (np.inf, 5.0), (3.0, 1e9)):  # Box2D refuses these rays, so does the walker
        with pytest.raises(AssertionError):
            lidar_at(x, y)
        with pytest.raises(AssertionError):
            env.box2d_lidar()


def test_lock_stepped_batches_go_one_slice_per_worker(one_by_one):
    """Large lock-step batches are cheapest; batches stepped one env at a time keep shrinking slices."""

    def batch(name):
        task = tasks.get(name)
        controller = Controller(task.obs_dim, task.act_dim)
        return EpisodeBatch(
            name, controller, np.tile(task.defaults, (23, 1)), np.zeros((23, controller.n_weights)), np.arange(23), 5
        )

    for name in ("bipedal", "walker2d", "ant"):
        assert backends.split_batch(batch(name), 2) == [(0, 11), (11, 23)]
    assert backends.split_batch(batch("bipedal").rows(0, 1), 4) == [(0, 1)]
    cuts = backends.split_batch(batch(one_by_one), 2)
    assert cuts[0] == (0, 6) and cuts[-1] == (22, 23) and all(a[1] == b[0] for a, b in itertools.pairwise(cuts))
