"""How often the report's 95% intervals hold the number they are about, on known answers.

Two kinds of interval are printed on the page besides the replication interval
(``benchmarks/replication_interval.py``):

- ``iqm``: the IQM's percentile-bootstrap interval over a cell's runs (``stats.iqm_ci``), against
  the true interquartile mean of the distribution the runs were drawn from, at 5 ... 30 runs, for
  normal, lognormal and bimodal scores (half the runs learned, half failed). The figures printed
  are ``analysis.stats.IQM_COVERAGE``, which the page quotes.
- ``effects``: the main- and total-effect intervals of a reliable chaos fit
  (``decomposition.effects``), against the analytic Sobol indices of the Ishigami function (3
  parameters, on the scored set of a 3-parameter walker2d space, with and without N(0, 1) noise
  on the values) and of the 4-parameter Sobol G-function (a = 0, 1, 4.5, 9, optimised Latin
  hypercubes). With noise the true share is of the noisy values' variance: V_i / (V + 1). The
  lowest coverage printed is ``space.decomposition.MEASURED_COVERAGE``.

    python benchmarks/interval_coverage.py [iqm] [effects] [--trials N]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator

import numpy as np
from scipy import integrate
from scipy import stats as sps
from scipy.stats import qmc

from morphgen import tasks
from morphgen.analysis import stats as st
from morphgen.space import decomposition

SHAPES: dict[str, tuple[Callable[[np.random.Generator, int], np.ndarray], sps.rv_continuous | None]] = {
    "normal": (lambda rng, k: rng.normal(0.0, 1.0, k), sps.norm()),
    "lognormal": (lambda rng, k: rng.lognormal(0.0, 1.0, k), sps.lognorm(1.0)),
    "bimodal": (lambda rng, k: rng.normal(0.0, 1.0, k) + 5.0 * rng.integers(0, 2, k), None),
}


def _bimodal_ppf(q: float) -> float:
    from scipy.optimize import brentq

    return brentq(lambda x: 0.5 * (sps.norm.cdf(x) + sps.norm.cdf(x - 5.0)) - q, -10.0, 15.0)


def true_iqm(shape: str) -> float:
    """The interquartile mean of the distribution ``shape`` draws from: E[X | q25 <= X <= q75]."""
    dist = SHAPES[shape][1]
    if dist is not None:
        lo, hi = dist.ppf(0.25), dist.ppf(0.75)
        return float(integrate.quad(lambda x: x * dist.pdf(x), lo, hi)[0] / 0.5)
    lo, hi = _bimodal_ppf(0.25), _bimodal_ppf(0.75)
    pdf = lambda x: 0.5 * (sps.norm.pdf(x) + sps.norm.pdf(x - 5.0))  # noqa: E731
    return float(integrate.quad(lambda x: x * pdf(x), lo, hi)[0] / 0.5)


def iqm_coverage(n: int, shape: str, trials: int, resamples: int) -> float:
    """The share of ``trials`` seeded cells of ``n`` runs whose IQM interval held the true IQM."""
    draw, truth = SHAPES[shape][0], true_iqm(shape)
    rng = np.random.default_rng([n, list(SHAPES).index(shape)])
    hits = 0
    for _ in range(trials):
        lo, hi = st.iqm_ci(draw(rng, n), seed=int(rng.integers(1 << 31)), resamples=resamples)
        hits += lo <= truth <= hi
    return hits / trials


def _ishigami(unit: np.ndarray) -> np.ndarray:
    x = unit * 2 * np.pi - np.pi
    return np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])


ISHIGAMI_VAR = 0.5 + 7**2 / 8 + 0.1 * np.pi**4 / 5 + 0.1**2 * np.pi**8 / 18
ISHIGAMI_MAIN = np.array([0.5 * (1 + 0.1 * np.pi**4 / 5) ** 2, 7**2 / 8, 0.0]) / ISHIGAMI_VAR
ISHIGAMI_TOTAL = ISHIGAMI_MAIN + np.array([1, 0, 1]) * 0.1**2 * np.pi**8 * (1 / 18 - 1 / 50) / ISHIGAMI_VAR
G_A = np.array([0.0, 1.0, 4.5, 9.0])
_G_PART = 1 / (3 * (1 + G_A) ** 2)
G_VAR = float(np.prod(1 + _G_PART) - 1)
G_MAIN = _G_PART / G_VAR
G_TOTAL = _G_PART * np.prod(1 + _G_PART) / (1 + _G_PART) / G_VAR


def _g_function(unit: np.ndarray) -> np.ndarray:
    return np.prod((np.abs(4 * unit - 2) + G_A) / (1 + G_A), axis=1)


def _walker_set(set_size: int, design_seed: int) -> np.ndarray:
    """The scored set (train and test) of a 3-parameter walker2d space, in the unit cube of its outer box."""
    space = {"thigh_left": {}, "shin_left": {}, "foot": {}, "set_size": set_size, "design_seed": design_seed}
    task = tasks.spaced("walker2d", space)
    points = np.concatenate([task.train_set(), task.test_set()])
    low, high = (np.array([p.outer[k] for p in task.varied]) for k in (0, 1))
    return (points - low) / (high - low)


Case = tuple[str, Callable[[int], np.ndarray], Callable[[np.ndarray, np.random.Generator], np.ndarray], float]


def effect_cases() -> Iterator[Case]:
    """(name, design by trial, values by points and noise, noise variance) of each known function."""
    noisy = lambda unit, rng: _ishigami(unit) + rng.normal(size=len(unit))  # noqa: E731
    clean = lambda unit, rng: _ishigami(unit)  # noqa: E731
    yield "Ishigami, 400 points, N(0, 1) noise", lambda t: _walker_set(256, t % 4), noisy, 1.0
    yield "Ishigami, 256 points, N(0, 1) noise", lambda t: _walker_set(128, t), noisy, 1.0
    yield "Ishigami, 256 points", lambda t: _walker_set(128, t), clean, 0.0
    for n in (128, 256):
        yield (
            f"G-function 4-D, {n} points",
            lambda t, n=n: qmc.LatinHypercube(4, optimization="random-cd", seed=t).random(n),
            lambda unit, rng: _g_function(unit),
            0.0,
        )


def _truth(name: str, noise: float) -> tuple[np.ndarray, np.ndarray]:
    if name.startswith("Ishigami"):
        return ISHIGAMI_MAIN * ISHIGAMI_VAR / (ISHIGAMI_VAR + noise), ISHIGAMI_TOTAL * ISHIGAMI_VAR / (
            ISHIGAMI_VAR + noise
        )
    return G_MAIN, G_TOTAL


def effects_coverage(case: Case, trials: int) -> dict[str, object]:
    """Per parameter, the share of reliable fits whose main and total intervals held the truth."""
    name, design, values, noise = case
    main, total = _truth(name, noise)
    held = {"main": np.zeros(len(main)), "total": np.zeros(len(main))}
    reliable, widths = 0, []
    for trial in range(trials):
        unit = design(trial)
        d = unit.shape[1]
        found = decomposition.effects(unit, values(unit, np.random.default_rng([7, trial])), np.zeros(d), np.ones(d))
        if not found["reliable"]:
            continue
        reliable += 1
        for key, truth in (("main", main), ("total", total)):
            low, high = found[f"{key}_ci"].T
            held[key] += (low <= truth + 1e-12) & (truth <= high + 1e-12)
        widths.append(float(np.mean(np.diff(found["total_ci"], axis=1))))
    share = max(reliable, 1)
    return {
        "case": name,
        "reliable": reliable,
        "trials": trials,
        "main": held["main"] / share,
        "total": held["total"] / share,
        "width": float(np.mean(widths)) if widths else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("parts", nargs="*", default=["iqm", "effects"], choices=["iqm", "effects"])
    parser.add_argument("--trials", type=int, default=None, help="default: 2000 for iqm, 40 for effects")
    parser.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples of the IQM interval")
    parser.add_argument("--runs", type=int, nargs="*", default=[5, 6, 7, 8, 10, 12, 15, 20, 25, 30])
    args = parser.parse_args()
    if "iqm" in args.parts:
        print("IQM interval (95%), share holding the true IQM")
        print("runs  " + "  ".join(f"{name:>9}" for name in SHAPES))
        for n in args.runs:
            cells = [iqm_coverage(n, shape, args.trials or 2000, args.resamples) for shape in SHAPES]
            print(f"{n:>4}  " + "  ".join(f"{c:>9.3f}" for c in cells), flush=True)
    if "effects" in args.parts:
        print("Effect intervals (95%) of reliable fits, share holding the analytic index, per parameter")
        lowest = 1.0
        for case in effect_cases():
            got = effects_coverage(case, args.trials or 40)
            lowest = min(lowest, float(got["main"].min()), float(got["total"].min()))
            print(
                f"{got['case']:<38} reliable {got['reliable']:>3}/{got['trials']}  "
                f"main {np.round(got['main'], 2)}  total {np.round(got['total'], 2)}  "
                f"mean width {got['width']:.3f}",
                flush=True,
            )
        print(f"lowest coverage: {lowest:.2f}")


if __name__ == "__main__":
    main()
