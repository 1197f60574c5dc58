"""Schedules: the statistics of many draws, and the bandit's update by hand."""

import numpy as np
import pytest
from scipy import stats

from morphgen import schedules, tasks

TASK = tasks.get("walker2d")
LOW, HIGH, GRID = TASK.train_low, TASK.train_high, TASK.validation_set()
N = 6000


def draws(name, **settings):
    sched = schedules.make(name, LOW, HIGH, GRID, **settings)
    rng = np.random.default_rng(42)
    return np.array([sched.propose(i, rng) for i in range(N)])


def standardised(x):
    return (x - (LOW + HIGH) / 2) / (HIGH - LOW)


@pytest.mark.parametrize("name", schedules.names())
def test_support_inside_training_box(name):
    x = draws(name)
    assert np.all(x >= LOW) and np.all(x <= HIGH)


def test_uniform_fills_the_box():
    z = standardised(draws("uniform")) + 0.5
    for col in z.T:
        assert stats.kstest(col, "uniform").pvalue > 0.001


def test_beta_puts_most_mass_near_the_edges():
    z = standardised(draws("beta")) + 0.5
    near_edge = (z < 0.1) | (z > 0.9)
    expected = 2 * stats.beta(0.1, 0.1).cdf(0.1)
    assert expected > 0.75
    assert near_edge.mean(axis=0) == pytest.approx([expected, expected], abs=0.02)
    assert (np.all(near_edge, axis=1)).mean() > 0.55, "mostly corners"


def test_gaussian_is_centred_with_the_configured_scale():
    for frac in (0.25, 0.15):
        z = standardised(draws("gaussian", sigma_fraction=frac))
        bound = 0.5 / frac
        expected_sd = frac * stats.truncnorm(-bound, bound).std()
        assert np.abs(z.mean(axis=0)).max() < 0.01
        assert z.std(axis=0) == pytest.approx([expected_sd] * 2, rel=0.04)


def test_cauchy_is_centred_with_the_configured_scale_and_heavier_tails():
    z = standardised(draws("cauchy"))
    g = standardised(draws("gaussian"))
    assert np.abs(np.median(z, axis=0)).max() < 0.01
    c = stats.cauchy(scale=0.25)
    lo, hi = c.cdf(-0.5), c.cdf(0.5)
    q75 = c.ppf(lo + 0.75 * (hi - lo))
    assert np.quantile(z, 0.75, axis=0) == pytest.approx([q75] * 2, abs=0.012)
    # near the box edges (|z| > 0.45, i.e. beyond 1.8 scales): exact truncated tail masses
    n = stats.norm(scale=0.25)
    cauchy_tail = (c.cdf(0.5) - c.cdf(0.45)) / (c.cdf(0.5) - 0.5)
    normal_tail = (n.cdf(0.5) - n.cdf(0.45)) / (n.cdf(0.5) - 0.5)
    assert cauchy_tail > 1.3 * normal_tail
    assert (np.abs(z) > 0.45).mean() == pytest.approx(cauchy_tail, abs=0.006)
    assert (np.abs(g) > 0.45).mean() == pytest.approx(normal_tail, abs=0.006)
    assert (np.abs(z) > 0.45).mean() > 1.2 * (np.abs(g) > 0.45).mean()


def test_incremental_walks_the_grid_in_order_and_wraps():
    x = draws("incremental")[:80]
    assert np.array_equal(x[:36], GRID)
    assert np.array_equal(x[36:72], GRID)
    assert np.all(np.diff(x[:6, 0]) > 0) and np.all(x[:6, 1] == x[0, 1]), "parameter 1 fastest"
    assert x[6, 1] > x[5, 1]


def test_random_is_uniform_over_the_36():
    x = draws("random")
    idx = [int(np.flatnonzero(np.all(row == GRID, axis=1))[0]) for row in x]
    counts = np.bincount(idx, minlength=36)
    assert len(counts) == 36
    assert stats.chisquare(counts).pvalue > 0.001


def test_bandit_updates_alpha_beta_exactly():
    b = schedules.make("bandit", LOW, HIGH, GRID, gamma=0.1, window=2)
    rng = np.random.default_rng(0)

    def play(arm, f):
        b.propose(0, rng)
        b.arm = arm  # force the arm so the hand computation is about the update alone
        b.observe(0, GRID[arm], f)

    play(3, 10.0)  # first generation: r = 0
    assert b.reward == 0
    assert b.alpha[3] == pytest.approx(1.0) and b.beta[3] == pytest.approx(2.0)
    play(3, 5.0)  # 5 < mean(10): r = 1
    assert b.reward == 1
    assert b.alpha[3] == pytest.approx(0.9 * 1 + 0.1 + 1) and b.beta[3] == pytest.approx(0.9 * 2 + 0.1)
    play(7, 7.5)  # mean(10, 5) = 7.5: a tie is no improvement
    assert b.reward == 0
    assert b.alpha[7] == pytest.approx(1.0) and b.beta[7] == pytest.approx(2.0)
    assert b.alpha[3] == pytest.approx(0.9 * 2.0 + 0.1) and b.beta[3] == pytest.approx(0.9 * 1.9 + 0.1)
    play(7, 6.0)  # window 2: mean(5, 7.5) = 6.25 -> r = 1
    assert b.reward == 1
    untouched = [k for k in range(36) if k not in (3, 7)]
    assert np.allclose(b.alpha[untouched], 1.0) and np.allclose(b.beta[untouched], 1.0)
    assert b.counts[3] == 2 and b.counts[7] == 2 and b.counts.sum() == 4


def test_bandit_authors_rule_includes_current_f_and_counts_ties():
    b = schedules.make("mab", LOW, HIGH, GRID, reward_rule="authors")
    rng = np.random.default_rng(0)
    b.propose(0, rng)
    b.observe(0, GRID[b.arm], 10.0)
    assert b.reward == 1, "f <= mean([f]) in the authors' code"


def test_bandit_prefers_an_arm_that_keeps_paying():
    b = schedules.make("bandit", LOW, HIGH, GRID)
    rng = np.random.default_rng(1)
    paying = 17
    picks = []
    for i in range(600):
        m = b.propose(i, rng)
        picks.append(b.arm)
        # a worsening trend, except that training on the paying arm improves f a lot
        b.observe(i, m, float(i) - 1000.0 * (b.arm == paying))
    late = np.bincount(picks[300:], minlength=36)
    assert late.argmax() == paying and late[paying] > 0.5 * 300


@pytest.mark.parametrize(
    ("name", "settings", "match"),
    [
        ("gaussian", {"sigma_fraction": 0}, "schedule.sigma_fraction must be a finite number > 0"),
        ("cauchy", {"scale_fraction": -1.0}, "schedule.scale_fraction"),
        ("beta", {"alpha": 0}, "schedule.alpha"),
        ("bandit", {"gamma": 2}, "schedule.gamma must be in \\[0, 1\\]"),
        ("bandit", {"window": 0}, "schedule.window"),
        ("bandit", {"reward_rule": "mine"}, "schedule.reward_rule must be one of paper, authors"),
        ("gaussian", {"sigma": 0.2}, "schedule.sigma: unknown setting.*allowed: sigma_fraction"),
        ("zigzag", {}, "unknown schedule 'zigzag'; allowed: random, incremental"),
    ],
)
def test_bad_settings_name_the_field(name, settings, match):
    with pytest.raises(ValueError, match=match):
        schedules.make(name, LOW, HIGH, GRID, **settings)


def _egreedy_coverage(**settings):
    """Arms used and the largest share of one arm, per seed, over 300 generations of i.i.d. scores."""
    used, top = [], []
    for seed in range(20):
        sched = schedules.make("egreedy", LOW, HIGH, GRID, **settings)
        rng, scores = np.random.default_rng(seed), np.random.default_rng(1000 + seed)
        arms = []
        for g in range(300):
            morphology = sched.propose(g, rng)
            arms.append(sched.arm)
            sched.observe(g, morphology, float(scores.normal()))
        counts = np.bincount(arms, minlength=len(GRID))
        used.append((counts > 0).sum())
        top.append(counts.max() / 300)
    return np.mean(used), np.mean(top)


def test_egreedy_starts_at_the_authors_action_value_and_keeps_every_arm_in_play():
    used, top = _egreedy_coverage()
    assert used > 35 and top < 0.2, (used, top)
    stuck_used, stuck_top = _egreedy_coverage(q_init=0.0)
    assert stuck_used < 25 and stuck_top > 0.8, (stuck_used, stuck_top)
    sched = schedules.make("egreedy", LOW, HIGH, GRID)
    assert sched.reward_rule == "authors" and np.all(sched.q == 0.5)
