"""Figures that say no more than the numbers: withheld fits drawn as withheld, bands on fitted curves,
every run a point at small n, filmstrips whose bodies fill their frames and whose labels read."""

from __future__ import annotations

import io
import shutil

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PathCollection, PolyCollection, QuadMesh
from PIL import Image

from morphgen import tasks, videos
from morphgen.analysis import figures, report
from morphgen.analysis import stats as st
from morphgen.space import decomposition


@pytest.fixture
def drawn(monkeypatch):
    """The figures a test draws, kept open instead of saved."""
    kept = []
    monkeypatch.setattr(figures, "_save", lambda fig, out, name: kept.append(fig) or out / f"{name}.png")
    return kept


def _scored(values_of, seed=0):
    """A 3-parameter walker2d space's scored set with ``values_of(unit points)`` as its mean scores,
    one variant "a", and its chaos fit."""
    task = tasks.spaced("walker2d", {"thigh_left": {}, "shin_left": {}, "foot": {}, "set_size": 64})
    points = np.concatenate([task.train_set(), task.test_set()])
    low, high = (np.array([p.outer[k] for p in task.varied]) for k in (0, 1))
    values = values_of((points - low) / (high - low), np.random.default_rng(seed))
    scores = pd.DataFrame(points, columns=list(task.param_names)).assign(task="walker2d", variant="a", score=values)
    return task, scores, {("walker2d", "a"): decomposition.chaos(points, values, low, high)}


def _curves(ax):
    return [line for line in ax.get_lines() if len(line.get_xdata()) == figures.CURVE_POINTS]


def test_a_withheld_fit_draws_no_surrogate_curve_or_map_but_raw_bin_means_and_a_placeholder(drawn, tmp_path):
    task, scores, fits = _scored(lambda unit, rng: rng.normal(size=len(unit)))  # noise: nothing to fit
    assert fits[("walker2d", "a")].q2 < decomposition.RELIABLE_Q2
    figures.main_effects(scores, task, tmp_path, fits)
    figures.partial_dependence(scores, task, (0, 1), tmp_path, fits)
    effects, maps = drawn
    panels = [ax for ax in effects.axes if ax.get_visible() and ax.get_xlabel()]
    assert panels and not any(_curves(ax) for ax in panels), "no surrogate curve of a withheld fit"
    assert all(ax.containers for ax in panels), "the raw bin means with their intervals instead"
    assert "raw bin means" in " ".join(t.get_text() for t in effects.legends[0].get_texts())
    (panel,) = [ax for ax in maps.axes if ax.get_title()]
    assert not [c for c in panel.collections if isinstance(c, QuadMesh)], "no map of a withheld fit"
    assert "withheld (Q2" in " ".join(t.get_text() for t in panel.texts) and "withheld" in panel.get_title()


def test_a_reliable_fit_s_main_effect_curve_carries_the_bootstrap_band_and_its_map_says_its_q2(drawn, tmp_path):
    task, scores, fits = _scored(
        lambda unit, rng: 5 * (unit[:, 1] - 0.5) ** 2 + unit[:, 0] + rng.normal(0, 0.05, len(unit))
    )
    chaos = fits[("walker2d", "a")]
    assert chaos.q2 > 0.9
    figures.main_effects(scores, task, tmp_path, fits)
    figures.partial_dependence(scores, task, (0, 1), tmp_path, fits)
    effects, maps = drawn
    for ax in (ax for ax in effects.axes if ax.get_xlabel()):
        (curve,) = _curves(ax)
        (band,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
        outline = band.get_paths()[0].vertices
        for x, y in zip(curve.get_xdata(), curve.get_ydata(), strict=True):
            at = outline[np.isclose(outline[:, 0], x), 1]
            assert at.min() - 1e-9 <= y <= at.max() + 1e-9 and at.max() > at.min(), "the curve inside a band"
    (panel,) = [ax for ax in maps.axes if ax.get_title()]
    assert [c for c in panel.collections if isinstance(c, QuadMesh)] and f"Q2 {chaos.q2:.2f}" in panel.get_title()


def test_the_opening_sentences_name_the_correction_the_pairwise_table_names():
    rng = np.random.default_rng(4)
    for variants in (("a", "b"), ("a", "b", "c")):
        runs = pd.DataFrame(
            [
                {"mode": "fresh", "task": "t", "variant": v, "set": "test", "seed": k, "score": float(x)}
                for i, v in enumerate(variants)
                for k, x in enumerate(rng.normal(i, 1, 6))
            ]
        )
        pairs, summary = st.pairwise(runs), st.summary(runs)
        (sentence,) = report._answers(summary, pairs, "holm")
        (correction,) = set(pairs["correction"])
        assert f", {correction} (runs" in sentence and "Holm p" not in sentence, sentence


@pytest.mark.parametrize("n", [3, 12])
def test_a_box_plot_shows_every_run_as_a_point_and_at_few_runs_the_points_lead(drawn, tmp_path, n):
    runs = pd.DataFrame(
        [
            {"task": "t", "set": "test", "variant": v, "seed": k, "score": float(k + i)}
            for i, v in enumerate("ab")
            for k in range(n)
        ]
    )
    figures.boxplot(runs, st.pairwise(runs.assign(mode="fresh")), "t", "test", tmp_path)
    (ax,) = drawn[0].axes
    points = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert sum(len(c.get_offsets()) for c in points) == 2 * n, "every run's score is a point"
    box = ax.lines[0].get_color()
    assert (box == "0.75") == (n < figures.FEW_RUNS), "below 10 runs the box is faint"


def _chromium():
    browser = next((p for n in ("chromium", "chromium-browser") if (p := shutil.which(n))), None)
    return browser, shutil.which("chromedriver")


@pytest.mark.browser
@pytest.mark.slow
def test_a_filmstrip_in_the_rendered_page_has_its_labels_inside_their_frames_and_bodies_filling_them(tmp_path):
    from helpers import run_dir

    browser, driver_path = _chromium()
    if browser is None or driver_path is None:
        pytest.skip("no Chromium here: apt-get install chromium chromium-driver (.ci/run installs them)")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium comes with the dev extra")
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    from morphgen.analysis.page import Page, write

    run = run_dir(tmp_path, generations=4)
    task = tasks.get("bipedal")
    morphs = [task.train_set()[17], task.test_set()[0]]
    labels = [f"{which}: {videos.film_label(task, m)}" for which, m in zip(("training", "test"), morphs, strict=True)]
    film = videos.filmstrip(run, morphs, tmp_path / "page" / "film-bipedal.png", labels=labels)
    index = write(
        Page("film", "1 of 1 runs scored", [], [], [], [("bipedal: a filmstrip", film)], {}, {}), tmp_path / "page"
    )
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1300,1200",
    ):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    try:
        driver.get(index.as_uri())
        image = driver.find_element(By.TAG_NAME, "img")
        shot = Image.open(io.BytesIO(image.screenshot_as_png)).convert("L")
    finally:
        driver.quit()
    natural = Image.open(film)
    assert shot.size[0] >= natural.size[0] * 0.95, "the page shows the filmstrip at its size"
    pixels = np.asarray(shot.resize(natural.size), dtype=float)
    row_height = videos.FILM_BAND + videos.FILM_FRAME[1]
    assert pixels.shape[0] == row_height * len(morphs)
    for row in range(len(morphs)):
        band = pixels[row * row_height : row * row_height + videos.FILM_BAND]
        ink = np.argwhere(band < 100)
        assert len(ink) > 20, "the row's label is drawn"
        assert ink[:, 0].min() > 0 and ink[:, 0].max() < videos.FILM_BAND - 1, "not cut at the band's top or bottom"
        assert ink[:, 1].min() > 0 and ink[:, 1].max() < natural.size[0] - 4, "not cut at the strip's end"
        for frame in range(natural.size[0] // videos.FILM_FRAME[0]):
            left = frame * videos.FILM_FRAME[0]
            corner = pixels[row * row_height + videos.FILM_BAND : row * row_height + videos.FILM_BAND + 16]
            text = np.argwhere(corner[:, left : left + videos.FILM_FRAME[0]] < 60)
            assert len(text) and text[:, 1].max() < videos.FILM_FRAME[0] - 2, "each step label inside its frame"
