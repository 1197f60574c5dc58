"""Beyond the paper: the authors' other schedules, the feature curriculum and which parameter matters."""

import numpy as np
import pandas as pd
import pytest
from helpers import straight_and_resumed, tiny_run
from scipy import stats

from morphgen import config as cfgmod
from morphgen import schedules, tasks
from morphgen.space import decomposition

TASK = tasks.get("bipedal")
LOW, HIGH, GRID = TASK.train_low, TASK.train_high, TASK.validation_set()
CENTRE = (LOW + HIGH) / 2


def walk(name, n, **settings):
    sched = schedules.make(name, LOW, HIGH, GRID, **settings)
    return sched, np.array([sched.propose(g, np.random.default_rng([7, g])) for g in range(n)])


def test_betawalk_visits_each_cycle_of_beta_draws_in_nearest_neighbour_order():
    spc = 50
    _, x = walk("betawalk", 40 * spc, samples_per_cycle=spc)
    z = (x - LOW) / (HIGH - LOW)
    for col in z.T:
        assert stats.kstest(col, stats.beta(0.1, 0.1).cdf).pvalue > 0.001, "each draw is Beta(0.1, 0.1)"
    for cycle in range(40):
        block = x[cycle * spc : (cycle + 1) * spc]
        previous = block[0] if cycle == 0 else x[cycle * spc - 1]
        for k in range(cycle == 0, spc):
            remaining = block[k:]
            distances = np.linalg.norm(remaining - previous, axis=1)
            assert distances[0] == distances.min(), (cycle, k)
            previous = block[k]
    _, wider = walk("betawalk", 20 * spc, alpha=0.2, beta=0.2)
    assert stats.kstest(((wider - LOW) / (HIGH - LOW))[:, 0], stats.beta(0.2, 0.2).cdf).pvalue > 0.001


def test_border_incremental_walks_the_authors_border_list_in_order():
    _, x = walk("border_incr", 50)
    w, h = np.unique(GRID[:, 0]), np.unique(GRID[:, 1])
    expected = [(v, e) for v in w for e in (h[0], h[-1])] + [(e, v) for v in h for e in (w[0], w[-1])]
    assert len(expected) == 24 and x[:24].tolist() == [list(map(float, p)) for p in expected]
    assert np.array_equal(x[24:48], x[:24]), "wraps around"
    on_border = np.isin(x[:, 0], [w[0], w[-1]]) | np.isin(x[:, 1], [h[0], h[-1]])
    assert on_border.all() and schedules.canonical("border_incr") == "border-incremental"


def test_gaussian_centred_on_the_upper_corner_is_the_authors_gauss_dec():
    _, x = walk("gaussian", 8000, mean="upper")
    assert np.all((x >= LOW) & (x <= HIGH))
    z = (x - HIGH) / (0.25 * (HIGH - LOW))  # a normal at the upper edge, sigma a quarter of the range, truncated
    expected = stats.truncnorm(-4, 0)
    assert z.mean(axis=0) == pytest.approx([expected.mean()] * 2, abs=0.03)
    assert z.std(axis=0) == pytest.approx([expected.std()] * 2, rel=0.04)
    with pytest.raises(ValueError, match="schedule.mean must be one of centre, upper"):
        schedules.make("gaussian", LOW, HIGH, GRID, mean="corner")


@pytest.mark.parametrize("first", [1, 2])
def test_the_feature_curriculum_varies_only_the_first_parameter_in_phase_one(first):
    sched, x = walk("feature-curriculum", 400, order=f"param{first}-first", horizon=400, phase_fraction=0.5)
    varied, held = first - 1, 2 - first
    phase1, phase2 = x[:200], x[200:]
    assert np.all(phase1[:, held] == CENTRE[held]) and len(np.unique(phase1[:, varied])) == 200
    assert len(np.unique(phase2[:, held])) == 200 and len(np.unique(phase2[:, varied])) == 200
    assert stats.kstest((phase1[:, varied] - LOW[varied]) / (HIGH - LOW)[varied], "uniform").pvalue > 0.001
    assert sched.record() == {"phase": 2, "first_param": first}


def test_auto_order_varies_first_the_parameter_the_scores_do_not_depend_on():
    for discriminative in (0, 1):
        sched = schedules.make("feature-curriculum", LOW, HIGH, GRID, horizon=100, decide_after=3)
        rng = np.random.default_rng(0)
        for g in range(3):
            assert np.array_equal(sched.propose(g, rng), CENTRE) and sched.record()["first_param"] == 0
            scores = 50 * GRID[:, discriminative] + rng.normal(0, 1, len(GRID))  # one parameter decides
            sched.observe_validation(g, scores)
            sched.observe(g, CENTRE, float(scores.mean()), 0.0)
        m = sched.propose(3, rng)
        assert sched.record() == {"phase": 1, "first_param": 2 - discriminative}
        assert m[discriminative] == CENTRE[discriminative] and m[1 - discriminative] != CENTRE[1 - discriminative]


def test_a_state_field_added_later_is_checkpointed_only_once_set():
    sched = schedules.make("feature-curriculum", LOW, HIGH, GRID, horizon=100, decide_after=1)
    rng = np.random.default_rng(0)
    sched.propose(0, rng)
    sched.observe_validation(0, 50 * GRID[:, 1])
    sched.observe(0, CENTRE, 1.0, 0.0)
    sched.propose(1, rng)
    state = sched.state()
    assert set(state) == {"first", "ranking", "phase", "seen", "sums"}, "on a grid the order is exact: no fit"
    restored = schedules.make("feature-curriculum", LOW, HIGH, GRID, horizon=100, decide_after=1)
    restored.load_state(state)
    assert restored.fit_q2 is None and restored.state() == state
    sched.fit_q2 = 0.5
    assert sched.state() == {**state, "fit_q2": 0.5}


def test_the_run_fills_the_curricular_horizon_and_an_extension_keeps_it():
    cfg = cfgmod.plan({"task": "walker2d", "schedule": {"name": "feature-curriculum"}})
    assert cfg.schedule.settings["horizon"] == 5000
    longer = cfgmod.plan({**cfg.to_dict(), "generations": 6000})
    assert longer.schedule.settings["horizon"] == 5000


def test_variance_decomposition_recovers_known_main_effects_and_sums_to_the_total():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, 3, 6), rng.normal(0, 1, 6)
    a, b = a - a.mean(), b - b.mean()
    additive = 10 + a[:, None] + b[None, :]
    shares = decomposition.variance_shares(additive)
    total = 6 * (a**2).sum() + 6 * (b**2).sum()
    assert shares["param1"] == pytest.approx(6 * (a**2).sum() / total)
    assert shares["param2"] == pytest.approx(6 * (b**2).sum() / total)
    assert shares["interaction"] == pytest.approx(0, abs=1e-12)
    noisy = additive + rng.normal(0, 0.5, (6, 6))
    assert sum(decomposition.variance_shares(noisy).values()) == pytest.approx(1)
    assert decomposition.discriminative(additive) == 0 and decomposition.discriminative(additive.T) == 1
    flat = GRID[:, 1] * 3.0
    assert decomposition.discriminative(decomposition.as_grid(GRID, flat)) == 1
    with pytest.raises(ValueError, match="full grid"):
        decomposition.as_grid(GRID[:-1], flat[:-1])


@pytest.mark.slow
@pytest.mark.parametrize(
    "schedule",
    [{"name": "feature-curriculum", "decide_after": 2, "horizon": 6}, {"name": "betawalk", "samples_per_cycle": 3}],
)
def test_a_resumed_run_equals_a_straight_one_across_phases_and_cycles(tmp_path, schedule):
    data = tiny_run(schedule=schedule, generations=6, checkpoint_every=1)
    a, b = straight_and_resumed(tmp_path, data, 3)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    if schedule["name"] == "feature-curriculum":
        assert a["phase"].tolist() == [0, 0, 1, 2, 2, 2]
        decided = a["first_param"].iloc[-1]  # recorded from the generation that decided it (the second) on
        assert decided in (1, 2) and a["first_param"].tolist() == [0, *[decided] * 5]
