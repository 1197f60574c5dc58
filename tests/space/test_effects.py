"""Main and total effects with their error: the chaos surrogate against analytic Sobol indices, its
leave-one-out Q², the withheld shares of a poor fit, and designs a reviewer accepts."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.stats import qmc

from morphgen import schedules, tasks
from morphgen.core import fixedmath
from morphgen.errors import ConfigError
from morphgen.space import decomposition, designs

ISHIGAMI_MAIN = np.array([0.3139, 0.4424, 0.0])
ISHIGAMI_TOTAL = np.array([0.5576, 0.4424, 0.2437])
G_A = np.array([0.0, 1.0, 4.5, 9.0, 99.0, 99.0, 99.0, 99.0])


def _ishigami(unit: np.ndarray) -> np.ndarray:
    x = unit * 2 * np.pi - np.pi
    return np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])


def _g_function(unit: np.ndarray) -> np.ndarray:
    return np.prod((np.abs(4 * unit - 2) + G_A) / (1 + G_A), axis=1)


def _g_truth() -> tuple[np.ndarray, np.ndarray]:
    v = 1 / (3 * (1 + G_A) ** 2)
    total_var = np.prod(1 + v) - 1
    return v / total_var, v * np.prod(1 + v) / (1 + v) / total_var


def _scored_set(space):
    task = tasks.spaced("walker2d", space)
    points = np.concatenate([task.train_set(), task.test_set()])
    low, high = (np.array([p.outer[k] for p in task.varied]) for k in (0, 1))
    return points, low, high


def test_on_the_ishigami_function_over_a_scored_set_the_main_and_total_effects_are_within_0_05_of_the_analytic():
    points, low, high = _scored_set({"thigh_left": {}, "shin_left": {}, "foot": {}})
    assert len(points) >= 400, "the presets' size: a training grid and a test design of 256"
    found = decomposition.effects(points, _ishigami((points - low) / (high - low)), low, high)
    assert np.abs(found["main"] - ISHIGAMI_MAIN).max() < 0.05
    assert np.abs(found["total"] - ISHIGAMI_TOTAL).max() < 0.05
    assert found["reliable"] and found["q2"] > 0.95 and found["degree"] >= 6
    for key in ("main", "total"):
        low_ci, high_ci = found[f"{key}_ci"].T
        assert np.all(low_ci <= found[key] + 1e-12) and np.all(found[key] <= high_ci + 1e-12)


def test_a_degree_2_fit_of_the_ishigami_function_tells_by_its_q2_that_it_is_worse_than_the_chosen_one():
    points, low, high = _scored_set({"thigh_left": {}, "shin_left": {}, "foot": {}})
    values = _ishigami((points - low) / (high - low))
    indices = decomposition._indices(3, 2, 1.0)
    low_degree, _ = decomposition._fit(points, values, low, high, indices)
    chosen = decomposition.chaos(points, values, low, high)
    assert low_degree.q2 < 0.5 < 0.95 < chosen.q2


def test_the_sobol_g_function_in_8d_is_estimated_at_a_large_design_and_never_overstated_at_a_small_one():
    main, total = _g_truth()
    big = qmc.LatinHypercube(8, optimization="random-cd", seed=1).random(512)
    found = decomposition.effects(big, _g_function(big), np.zeros(8), np.ones(8))
    assert found["reliable"] and np.abs(found["main"] - main).max() < 0.1
    # the kink of |4x - 2| is what a polynomial misses: it goes to the unexplained share, no further
    assert np.all(total <= found["total"] + found["unexplained"] + 0.02)
    assert np.all(found["total"] <= total + 0.02)
    small = qmc.LatinHypercube(8, optimization="random-cd", seed=1).random(48)
    poor = decomposition.effects(small, _g_function(small), np.zeros(8), np.ones(8))
    assert poor["main"][4:].max() < 0.05, "the four inert parameters take no share"
    assert poor["main"].sum() + poor["unexplained"] <= 1 + 1e-9
    assert poor["reliable"] == (poor["q2"] >= decomposition.RELIABLE_Q2)


def test_pure_noise_is_unexplained_and_not_reliable_instead_of_shared_out_over_the_parameters():
    rng = np.random.default_rng(3)
    points = qmc.LatinHypercube(5, seed=2).random(48)
    found = decomposition.effects(points, rng.normal(size=48), np.zeros(5), np.ones(5))
    assert not found["reliable"] and found["q2"] < 0.2
    assert found["unexplained"] > 0.5 and found["total"].max() < 0.5


def test_constant_scores_have_no_effects_instead_of_shared_out_rounding_noise():
    points = qmc.LatinHypercube(3, seed=0).random(40)
    found = decomposition.effects(points, np.full(40, 7.3), np.zeros(3), np.ones(3))
    assert not found["main"].any() and not found["total"].any() and found["unexplained"] == 0.0


def test_the_leave_one_out_residuals_are_those_of_refits_without_each_point():
    rng = np.random.default_rng(0)
    points = rng.uniform(size=(30, 3))
    values = points[:, 0] ** 2 + np.sin(3 * points[:, 1]) + rng.normal(0, 0.1, 30)
    indices = decomposition._indices(3, 2, 1.0)
    fit, _ = decomposition._fit(points, values, np.zeros(3), np.ones(3), indices)
    for i in (0, 7, 29):
        rest = np.delete(np.arange(30), i)
        alone, _ = decomposition._fit(points[rest], values[rest], np.zeros(3), np.ones(3), indices)
        assert values[i] - alone.predict(points[i : i + 1])[0] == pytest.approx(fit.loo[i], rel=1e-9)


def test_the_fixed_order_inverse_matches_numpy_and_gives_a_dependent_column_nothing():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 6))
    gram = fixedmath.matmul(x.T, x)
    assert np.abs(gram - x.T @ x).max() < 1e-12
    assert np.abs(fixedmath.inverse(gram) - np.linalg.inv(x.T @ x)).max() < 1e-12
    doubled = np.concatenate([x[:, :2], 2 * x[:, :1], x[:, 2:]], axis=1)
    y = rng.normal(size=40)
    inv = fixedmath.inverse(fixedmath.matmul(doubled.T, doubled))
    coef = fixedmath.matmul(inv, fixedmath.matmul(doubled.T, y[:, None]))[:, 0]
    assert coef[2] == 0.0 and np.allclose(doubled @ coef, x @ np.linalg.lstsq(x, y, rcond=None)[0])


def test_a_surrogate_s_main_effect_curve_is_flat_in_the_parameters_the_score_does_not_depend_on():
    points, low, high = _scored_set({"thigh_left": {}, "shin_left": {}, "foot": {}})
    values = 10 * (points[:, 1] - 0.5) ** 2  # shin_left alone, its optimum mid-range
    fit = decomposition.chaos(points, values, low, high)
    xs = np.tile((low + high) / 2, (21, 1))
    swings = []
    for k in range(3):
        at = xs.copy()
        at[:, k] = np.linspace(low[k], high[k], 21)
        swings.append(np.ptp(fit.marginal([k], at)))
    assert swings[0] < 1e-6 * swings[1] and swings[2] < 1e-6 * swings[1]


def test_the_auto_order_finds_a_mid_range_optimum_in_5d_at_36_points_and_records_how_sure_it_is():
    space = {"thigh_left": {}, "thigh_right": {}, "shin_left": {}, "shin_right": {}, "foot": {}}
    task = tasks.spaced("walker2d", space)
    grid = task.validation_set()
    unit = (grid - task.train_low) / (task.train_high - task.train_low)
    means = 40 * (unit[:, 1] - 0.5) ** 2 + 0.1 * unit[:, 0] + 0.1 * unit[:, 2] + 0.1 * unit[:, 3] + 0.1 * unit[:, 4]
    s = schedules.make("feature-curriculum", task.train_low, task.train_high, grid, order="auto", decide_after=2)
    assert s.record()["order_fit"] == "undecided"
    for g in range(2):
        s.observe_validation(g, means)
    assert s.ranking[-1] == 1, "thigh_right holds nearly all the variance, its optimum mid-range"
    words = s.record()["order_fit"]
    assert words.startswith("Q2 ") and float(words.split()[1]) > 0.9 and "poor" not in words
    noisy = schedules.make("feature-curriculum", task.train_low, task.train_high, grid, order="auto", decide_after=1)
    noisy.observe_validation(0, np.random.default_rng(0).normal(size=len(grid)))
    assert noisy.record()["order_fit"].endswith("poor")
    restored = schedules.make("feature-curriculum", task.train_low, task.train_high, grid, order="auto")
    restored.load_state(s.state())
    assert restored.record() == s.record()


def test_designs_are_optimised_latin_hypercubes_or_sobol_sets_of_a_power_of_two_with_no_warning():
    eight = {f"{part}_{k}": {} for k in range(1, 5) for part in ("upper_leg", "lower_leg")}
    lhs = tasks.spaced("ant", eight)
    assert lhs.design == "lhs" and len(lhs.validation_set()) == 36
    plain = [qmc.discrepancy(qmc.LatinHypercube(8, seed=np.random.default_rng([0, k])).random(36)) for k in range(20)]
    ours = designs.discrepancy(lhs.validation_set(), lhs.train_low, lhs.train_high)  # as set_quality says it
    assert ours < min(plain), "random-cd beats every plain Latin hypercube"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sobol = tasks.spaced("ant", {**eight, "design": "sobol"})
        assert len(sobol.validation_set()) == 32 and len(sobol.test_set()) == 256
    assert designs.size("sobol", 36) == 32 and designs.size("lhs", 36) == 36


def test_incremental_over_a_design_tours_nearest_neighbours_from_the_low_corner():
    task = tasks.spaced("walker2d", {"thigh_left": {}, "shin_left": {}, "foot": {}})
    grid = task.validation_set()
    s = schedules.make("incremental", task.train_low, task.train_high, grid)
    walk = np.array([s.propose(g, np.random.default_rng(0)) for g in range(len(grid))])
    assert len(np.unique(walk, axis=0)) == len(grid), "every point once per lap"
    unit = (walk - task.train_low) / (task.train_high - task.train_low)
    corner = np.linalg.norm((grid - task.train_low) / (task.train_high - task.train_low), axis=1).argmin()
    assert np.array_equal(walk[0], grid[corner])
    tour = np.linalg.norm(np.diff(unit, axis=0), axis=1).mean()
    by_last = grid[np.lexsort(grid.T)]
    sorted_step = np.linalg.norm(
        np.diff((by_last - task.train_low) / (task.train_high - task.train_low), axis=0), axis=1
    )
    assert tour < 0.6 * sorted_step.mean()
    assert np.array_equal(s.propose(len(grid), np.random.default_rng(0)), walk[0]), "it wraps around"


def test_the_degree_search_goes_on_past_degrees_that_do_no_better_so_ishigami_at_256_points_is_fitted():
    task = tasks.spaced("walker2d", {"thigh_left": {}, "shin_left": {}, "foot": {}, "set_size": 128})
    points = np.concatenate([task.train_set(), task.test_set()])
    low, high = (np.array([p.outer[k] for p in task.varied]) for k in (0, 1))
    assert len(points) == 256
    found = decomposition.effects(points, _ishigami((points - low) / (high - low)), low, high)
    assert found["reliable"] and found["q2"] > 0.9 and found["degree"] >= 7, (found["degree"], found["q2"])
    assert np.abs(found["main"] - ISHIGAMI_MAIN).max() < 0.03 and np.abs(found["total"] - ISHIGAMI_TOTAL).max() < 0.03


def test_effect_intervals_hold_the_analytic_indices_with_noise_and_an_inert_share_reaches_zero():
    points, low, high = _scored_set({"thigh_left": {}, "shin_left": {}, "foot": {}})
    clean = _ishigami((points - low) / (high - low))
    variance = 0.5 + 7**2 / 8 + 0.1 * np.pi**4 / 5 + 0.1**2 * np.pi**8 / 18
    shrink = variance / (variance + 1.0)  # with N(0, 1) noise each share is of the noisy values' variance
    held = {"main": np.zeros(3), "total": np.zeros(3)}
    for seed in range(5):
        noisy = clean + np.random.default_rng(seed).normal(size=len(clean))
        found = decomposition.effects(points, noisy, low, high)
        assert found["reliable"]
        for key, truth in (("main", ISHIGAMI_MAIN * shrink), ("total", ISHIGAMI_TOTAL * shrink)):
            held[key] += (found[f"{key}_ci"][:, 0] <= truth + 1e-12) & (truth <= found[f"{key}_ci"][:, 1] + 1e-12)
        assert found["main_ci"][2, 0] == 0.0, "the inert x3's main effect can be 0"
    assert held["main"].min() >= 4 and held["total"].min() >= 4, held
    a = G_A[:4]
    part = 1 / (3 * (1 + a) ** 2)
    x1_total = part[0] * np.prod(1 + part[1:]) / (np.prod(1 + part) - 1)  # 0.787
    for seed in range(2):  # the G-function's kink: what the basis misses may be x1's
        design = qmc.LatinHypercube(4, optimization="random-cd", seed=seed).random(256)
        values = np.prod((np.abs(4 * design - 2) + a) / (1 + a), axis=1)
        found = decomposition.effects(design, values, np.zeros(4), np.ones(4))
        assert found["reliable"] and found["total"][0] < x1_total, "the fit itself is low: the kink is missed"
        assert found["total_ci"][0, 0] <= x1_total <= found["total_ci"][0, 1], found["total_ci"][0]


def test_a_nan_or_infinite_score_is_refused_by_effects_and_by_the_auto_order():
    points = qmc.LatinHypercube(3, seed=0).random(40)
    for bad in (np.nan, np.inf):
        values = points.sum(axis=1)
        values[3] = bad
        with pytest.raises(ConfigError, match=r"effects: score (nan|inf) at position 3 is not a finite number"):
            decomposition.effects(points, values, np.zeros(3), np.ones(3))
    low, high = np.zeros(5), np.ones(5)
    curriculum = schedules.make("feature-curriculum", low, high, qmc.LatinHypercube(5, seed=1).random(36))
    scores = np.ones(36)
    scores[4] = np.nan
    with pytest.raises(ConfigError, match=r"feature-curriculum.*validation: score nan at position 4"):
        for generation in range(10):
            curriculum.observe_validation(generation, scores)
