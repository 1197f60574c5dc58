"""Statistics against known values; a report from a tiny real experiment, partial ones, and bad directories."""

import json
import re
import shutil

import numpy as np
import pandas as pd
import pytest
from helpers import built_once, tiny_spec
from PIL import Image
from scipy import stats as sps

from morphgen import experiment, store, tasks
from morphgen.analysis import figures, paper, report
from morphgen.analysis import stats as st
from morphgen.cli import main as cli_main
from morphgen.errors import ConfigError, RunDirError

SPEC = tiny_spec(
    name="tiny-report",
    seeds=[0, 1, 2],
    variants={"random": {"schedule": "random"}, "bandit": {"schedule": "bandit"}},
    scoring={"modes": ["fresh", "validation"]},
)


def test_mann_whitney_p_is_scipys_and_a12_holm_iqm_match_hand_worked_values():
    rng = np.random.default_rng(3)
    a, b = rng.normal(0, 1, 12), rng.normal(0.8, 1, 12)
    runs = pd.DataFrame(
        {"task": "t", "set": "test", "variant": ["a"] * 12 + ["b"] * 12, "seed": list(range(24)), "score": [*a, *b]}
    )
    row = st.pairwise(runs).iloc[0]
    assert row["p"] == sps.mannwhitneyu(a, b, alternative="two-sided").pvalue
    assert row["stars_paper"] == st.stars(row["p"]) and row["min_p"] == st.min_p(12, 12) and row["test"] == "normal"
    assert st.a12([1, 2, 3], [2, 3, 4]) == pytest.approx(7 / 9)  # 6 wins, 2 ties of 9 pairs
    assert st.a12([2, 3, 4], [1, 2, 3]) == pytest.approx(2 / 9)
    assert np.allclose(st.holm(np.array([0.01, 0.04, 0.03, 0.005])), [0.03, 0.06, 0.06, 0.02])
    assert st.iqm(np.arange(1, 9)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert st.stars(0.004) == "**" and st.stars(0.03) == "*" and st.stars(0.2) == ""


def test_bootstrap_interval_is_reproducible_from_its_seed():
    x = np.random.default_rng(0).normal(size=30)
    assert st.iqm_ci(x, seed=5) == st.iqm_ci(x, seed=5)
    assert st.iqm_ci(x, seed=5) != st.iqm_ci(x, seed=6)
    lo, hi = st.iqm_ci(x, seed=5)
    assert lo < st.iqm(x) < hi


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    spec = experiment.spec_from_dict(SPEC)

    def run(exp):
        experiment.run_experiment(spec, exp, jobs=2, progress=False)

    return built_once(tmp_path_factory.mktemp("report"), "report-exp", run, "exp")


def _check_pngs(folder):
    pngs = sorted(folder.glob("*.png"))
    for png in pngs:
        with Image.open(png) as image:
            image.verify()
        with Image.open(png) as image:
            pixels = np.asarray(image.convert("L"), dtype=float)
        assert pixels.std() > 5 and len(np.unique(pixels)) > 20, f"{png.name} looks blank"
        if not png.name.startswith("film-"):  # a filmstrip is a still, not a figure
            assert png.with_suffix(".pdf").stat().st_size > 1000
    return {p.name for p in pngs}


@pytest.mark.slow
def test_a_report_holds_every_table_and_figure(tiny, capsys):
    assert cli_main(["report", str(tiny)]) == 0
    out = tiny / "report"
    assert capsys.readouterr().out.strip() == f"report: {out / 'index.html'}"
    for name in ("per-run.csv", "summary.csv", "pairwise.csv", "summary.md", "index.html"):
        assert (out / name).stat().st_size > 0, name
    names = _check_pngs(out)
    expected = {f"box-bipedal-{s}.png" for s in ("train", "test", "all")}
    expected |= {"heat-bipedal.png", "arms-bipedal.png", "sampled-bipedal.png", "curves-bipedal.png"}
    expected |= {"film-bipedal.png", "variance-bipedal.png"}  # bipedal renders through pygame, no OpenGL needed
    assert expected <= names
    page = (out / "index.html").read_text()
    refs = re.findall(r"""(?:src|href)=['"]([^'"]+)['"]""", page)
    assert refs and all(r.startswith("data:image/png;base64,") for r in refs), "the page must be self-contained"
    assert page.count("<img") == len(names)
    summary = pd.read_csv(out / "summary.csv")
    assert set(summary["set"]) == {"train", "test", "all"} and set(summary["n"]) == {3}
    assert set(summary["mode"]) == {"fresh", "validation"}
    assert summary["iqm_lo"].isna().all(), "no interval from 3 runs"
    pairs = pd.read_csv(out / "pairwise.csv")
    assert len(pairs) == 6 and {"p", "stars_paper", "a12", "p_holm", "stars", "min_p"} <= set(pairs.columns)
    answers = re.findall(r"<li>(.*?)</li>", page)
    assert [a.split(":")[0] for a in answers[:3]] == ["bipedal, train", "bipedal, test", "bipedal, all"]
    assert all("median" in a and "A12 =" in a and ", uncorrected (one comparison) (runs" in a for a in answers[:3])
    assert set(pairs["correction"]) == {"uncorrected (one comparison)"}, "the bullets name the table's correction"
    assert "the smallest two-sided Mann-Whitney p the design can reach is 0.100: no difference here can be" in page
    assert "50,000 resamples" in page and "only 3 runs" in page
    variance = pd.read_csv(out / "variance.csv")
    assert set(variance["part"]) == {"leg_width", "leg_height", "interaction"}
    assert np.allclose(variance.groupby("variant")["share"].sum(), 1.0) and variance["share"].between(0, 1).all()
    scores = pd.read_csv(tiny / "scores.csv")
    fresh = scores[(scores["mode"] == "fresh") & (scores["variant"] == "random")]
    heat = fresh.pivot_table(index="leg_width", columns="leg_height", values="score", aggfunc="mean").to_numpy()
    centred = heat - heat.mean()
    width_share = 10 * (centred.mean(axis=1) ** 2).sum() / (centred**2).sum()  # 10 x 10 outer grid
    random = variance[variance["variant"] == "random"].set_index("part")["share"]
    assert random["leg_width"] == pytest.approx(width_share)
    tex = (out / "summary.tex").read_text()
    assert tex.startswith("\\begin{tabular}") and "\\toprule" in tex and "\\bottomrule" in tex
    assert tex.count("\\\\\n") == len(summary) + 1
    md = (out / "summary.md").read_text()
    assert all(f"]({n})" in md for n in names) and "3 of 3" not in md and "6 of 6 runs scored" in md


def test_a_figure_drawn_again_a_day_later_from_the_same_numbers_is_the_same_bytes_as_png_and_pdf(tmp_path, monkeypatch):
    from morphgen.analysis import figures

    rows = pd.DataFrame({"generation": [0, 1, 2] * 2, "f": [3.0, 2.0, 1.5, 2.5, 2.0, 1.0], "task": "bipedal"})
    rows["variant"], rows["seed"] = "random", [0, 0, 0, 1, 1, 1]
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")  # the clock matplotlib reads, where it reads one
    first = figures.curves(rows, "bipedal", tmp_path / "a")
    monkeypatch.setenv("SOURCE_DATE_EPOCH", str(1700000000 + 86400))
    again = figures.curves(rows, "bipedal", tmp_path / "b")
    for suffix in (".png", ".pdf"):
        assert first.with_suffix(suffix).read_bytes() == again.with_suffix(suffix).read_bytes(), suffix


def test_a_partial_experiment_with_one_variant_still_reports_and_says_so(tiny, tmp_path):
    exp = tmp_path / "partial"
    shutil.copytree(tiny, exp)
    spec = store.read_spec(exp)
    spec["variants"] = {"random": spec["variants"]["random"]}
    spec["seeds"] = [0, 1, 2, 3]  # seed 3 never ran
    store.write_spec(exp, spec)
    scores = pd.read_csv(exp / "scores.csv")
    scores[scores["variant"] == "random"].to_csv(exp / "scores.csv", index=False)
    run = exp / "runs/bipedal/random/seed-1"  # continued elsewhere with --accept-kernel-change
    config = json.loads((run / "config.json").read_text())
    other = {**config["kernels"], "libm_fingerprint": "0" * 16}
    history = [{"from_generation": 0, "kernels": other}, {"from_generation": 2, "kernels": config["kernels"]}]
    (run / "config.json").write_text(json.dumps({**config, "kernel_history": history}))
    assert experiment.status(exp)["mixed_kernels"].tolist() == [1]
    page = report.build(exp).read_text()
    assert "3 of 4 runs scored (the others are unfinished or not completely scored: `morphgen score" in page
    assert "one variant, nothing to compare" in page
    assert "runs/bipedal/random/seed-1: its numbers mix math kernels" in page
    _check_pngs(exp / "report")


def test_a_report_stopped_half_way_leaves_the_report_directory_as_it_was(tiny, tmp_path, monkeypatch):
    from morphgen.analysis import figures
    from morphgen.errors import Stopped

    exp = shutil.copytree(tiny, tmp_path / "exp")
    shutil.rmtree(exp / "report", ignore_errors=True)
    (exp / "report").mkdir()
    (exp / "report" / "summary.md").write_text("the report before")

    def stopped(*args, **kwargs):
        raise Stopped("stopped", 2)

    monkeypatch.setattr(figures, "heatmaps", stopped)
    with pytest.raises(Stopped):
        report.build(exp)
    assert [p.name for p in (exp / "report").iterdir()] == ["summary.md"]
    assert (exp / "report" / "summary.md").read_text() == "the report before"
    assert not [p for p in exp.iterdir() if store.is_temporary(p)], "a temporary directory was left"


def _as(tiny, path, name, report_table=None):
    """A copy of the tiny experiment under another name and ``[report]`` table."""
    shutil.copytree(tiny, path)
    spec = store.read_spec(path)
    spec["name"] = name
    spec.pop("report", None)
    if report_table is not None:
        spec["report"] = report_table
    store.write_spec(path, spec)
    return path


@pytest.mark.slow
def test_the_paper_tables_come_from_report_compare_never_from_the_name(tiny, tmp_path):
    exp = _as(tiny, tmp_path / "mine", "my-bandit-replication", {"compare": "paper:mab"})
    report.build(exp)
    table = pd.read_csv(exp / "report" / "paper-vs-this.csv")
    assert set(table["schedule"]) == {"random", "bandit"} and set(table["set"]) == {"train", "test"}
    random_test = table[(table["schedule"] == "random") & (table["set"] == "test")].iloc[0]
    assert random_test["paper_median"] == 11.92 and random_test["n"] == 3 and random_test["generations"] == 3
    runs = st.per_run(pd.read_csv(exp / "scores.csv"))
    for scoring, column in (("validation", "median_as_paper"), ("fresh", "median_fresh")):
        cell = runs[(runs["mode"] == scoring) & (runs["variant"] == "random") & (runs["set"] == "test")]
        assert random_test[column] == pytest.approx(cell["score"].median())
    assert pd.isna(random_test["selection_gap"]), "no selection on test morphologies: no selection gap"
    random_train = table[(table["schedule"] == "random") & (table["set"] == "train")].iloc[0]
    assert random_train["selection_gap"] == pytest.approx(
        random_train["median_as_paper"] - random_train["median_fresh"]
    )
    ran = table[table["n"] > 0]
    assert set(table.loc[table["n"] == 0, "task"]) == {"walker2d", "ant"}, "the paper's other cells are rows"
    assert (table.loc[table["n"] == 0, "paper_note"].str.endswith("not in this experiment)")).all()
    assert set(ran["interval_mode"]) == {"validation"}
    medians = st.per_run(pd.read_csv(exp / "scores.csv"), "median")
    cell = medians[(medians["mode"] == "validation") & (medians["variant"] == "random") & (medians["set"] == "test")]
    assert random_test["median_as_paper_of_run_medians"] == pytest.approx(cell["score"].median())
    assert pd.isna(random_test["interval_lo"]) and pd.isna(random_test["paper_inside"]), "3 runs: no interval"
    assert table[(table["schedule"] == "bandit") & (table["set"] == "test")].iloc[0]["paper_note"] == (
        "not significant vs random"
    )
    claims = pd.read_csv(exp / "report" / "paper-claims.csv")
    ran = claims[~claims["verdict"].str.startswith("not run")]
    assert set(claims["pair"]) == {"bandit vs random"} and set(ran["paper"]) <= {"significant", "not significant"}
    assert list(ran["aggregate"]) == ["mean", "mean", "median", "median"]  # bipedal train and test, both ways
    assert set(ran["verdict"]) == {"inconclusive (power 0.00 at n = 3 vs 3)"}, "3 vs 3 runs cannot reach p < 0.05"
    assert set(claims["verdict"]) - set(ran["verdict"]) == {
        "not run (walker2d not in this experiment)",
        "not run (ant not in this experiment)",
    }, "every claim of the study is a row"
    page = (exp / "report" / "index.html").read_text()
    assert "The paper vs this experiment" in page and "the paper&#x27;s criterion" in page
    assert "uncorrected, * p &lt; 0.05, ** p &lt; 0.01 (the paper&#x27;s captions; the authors&#x27; plotting" in page
    assert (exp / "report" / "paper-vs-this.tex").read_text().startswith("\\begin{tabular}")
    preset = _as(tiny, tmp_path / "preset", "paper-mab", {"compare": "paper:mab"})
    report.build(preset)
    for name in ("paper-vs-this.csv", "paper-claims.csv", "pairwise.csv"):
        assert (preset / "report" / name).read_bytes() == (exp / "report" / name).read_bytes(), name
    named, plain = _as(tiny, tmp_path / "named", "paper-mab"), _as(tiny, tmp_path / "plain", "plain")
    report.build(named)
    report.build(plain)
    assert not {"paper-vs-this.csv", "paper-claims.csv"} & {p.name for p in (named / "report").iterdir()}
    for name in ("summary.csv", "pairwise.csv"):
        assert (named / "report" / name).read_bytes() == (plain / "report" / name).read_bytes(), name


@pytest.mark.slow
def test_without_validation_scores_the_paper_table_says_it_used_fresh_ones(tiny, tmp_path):
    exp = _as(tiny, tmp_path / "fresh-only", "fresh-only", {"compare": "paper:mab"})
    scores = pd.read_csv(exp / "scores.csv")
    scores[scores["mode"] == "fresh"].to_csv(exp / "scores.csv", index=False)
    page = report.build(exp).read_text()
    table = pd.read_csv(exp / "report" / "paper-vs-this.csv")
    ran = table[table["n"] > 0]
    assert set(ran["interval_mode"]) == {"fresh"} and table["median_as_paper"].isna().all()
    assert "there the replication interval and paper_inside use fresh scores" in page


def test_a_claim_is_judged_by_direction_and_by_what_the_design_can_reach():
    def pairs(a_scores, b_scores):
        runs = pd.DataFrame(
            {
                "mode": "validation",
                "task": "walker2d",
                "set": "test",
                "variant": ["bandit"] * len(a_scores) + ["random"] * len(b_scores),
                "seed": range(len(a_scores) + len(b_scores)),
                "score": [*a_scores, *b_scores],
            }
        )
        return {"mean": st.pairwise(runs)}

    low, high = np.arange(10.0), np.arange(10.0) + 100  # the paper: bandit better (lower), significant
    claim = lambda p: paper.claims_table("paper:mab", p)  # noqa: E731
    mask = lambda t: t[(t["task"] == "walker2d") & (t["set"] == "test")].iloc[0]  # noqa: E731
    assert mask(claim(pairs(low, high)))["verdict"] == "agree"
    reversed_ = mask(claim(pairs(high, low)))
    assert reversed_["verdict"] == "opposite" and reversed_["ours"] == "significant, random better"
    underpowered = mask(claim(pairs(low, low + 0.5)))
    assert underpowered["verdict"] == "inconclusive (power 0.34 at n = 10 vs 10)" and underpowered["p"] > 0.05
    many = np.arange(30.0)
    assert mask(claim(pairs(many, many + 0.5)))["verdict"] == "disagree", "30 vs 30: power 0.83 at a large effect"
    assert mask(claim(pairs(low[:3], high[:3])))["verdict"] == "inconclusive (power 0.00 at n = 3 vs 3)"


def test_one_formatter_writes_the_same_digits_in_markdown_html_and_latex():
    frame = pd.DataFrame(
        {"variant": ["a<b|c", "d"], "median": [-756.756, 1432.5], "p": [4.1e-5, 0.0412], "n": [3, 30], "x": [None, 1.0]}
    )
    md, tex = st.markdown(frame), st.latex(frame)
    html_table = st.text_frame(frame).to_html(index=False)
    for digits in ("-756.76", "1432.50", "4.1e-05", "0.041"):
        assert digits in md and digits in tex and digits in html_table, digits
    assert "None" not in md + tex + html_table and "nan" not in md + tex + html_table
    assert "a&lt;b\\|c" in md and r"a\textless{}b\textbar{}c" in tex and "a&lt;b|c" in html_table


@pytest.mark.slow
def test_the_replication_interval_covers_as_often_as_the_page_says_at_10_runs():
    rng = np.random.default_rng(2024)
    trials, hits = 1500, 0
    for _ in range(trials):
        ours, theirs = rng.normal(0, 1, 10), rng.normal(0, 1, 30)
        lo, hi = st.median_interval(ours, 30, seed=int(rng.integers(1 << 31)), resamples=2000)
        hits += lo <= np.median(theirs) <= hi
    assert abs(hits / trials - paper.interval_coverage(10)) <= 0.02, (hits / trials, paper.interval_coverage(10))


def test_min_p_is_the_smallest_p_the_papers_scipy_call_returns_at_9_vs_9_and_30_vs_30():
    import itertools

    ranks = np.arange(18.0)
    firsts = np.array(list(itertools.combinations(range(18), 9)))  # every way 9 vs 9 distinct scores can fall
    mask = np.zeros((len(firsts), 18), dtype=bool)
    mask[np.arange(len(firsts))[:, None], firsts] = True
    x, y = ranks[np.nonzero(mask)[1]].reshape(-1, 9), ranks[np.nonzero(~mask)[1]].reshape(-1, 9)
    every = sps.mannwhitneyu(x, y, alternative="two-sided", axis=1).pvalue
    assert st.min_p(9, 9) == every.min() == pytest.approx(4.1e-4, rel=0.01)
    assert st.mann_whitney_method(x[0], y[0]) == "normal" and st.mann_whitney_method(x[0][:8], y[0]) == "exact"
    separated = sps.mannwhitneyu(np.arange(30.0), np.arange(30.0, 60.0), alternative="two-sided").pvalue
    one_swap = sps.mannwhitneyu(np.r_[np.arange(29.0), 30.0], np.r_[29.0, np.arange(31.0, 60.0)]).pvalue
    assert st.min_p(30, 30) == separated == pytest.approx(3.0e-11, rel=0.01) and one_swap > separated
    for n in (3, 8, 9, 30):
        a, b = np.arange(n) + 0.5, np.arange(n, 2 * n) + 0.5
        method = st.mann_whitney_method(a, b)
        assert (
            st.mann_whitney(a, b)
            == sps.mannwhitneyu(a, b, method="exact" if method == "exact" else "asymptotic").pvalue
        )


@pytest.mark.slow
def test_median_interval_holds_an_independent_replications_median_at_its_level():
    rng = np.random.default_rng(11)
    hits, iqm_hits, trials = 0, 0, 400
    for _ in range(trials):
        ours, theirs = rng.lognormal(0, 1, 30), rng.lognormal(0, 1, 30)  # skewed, as scores over runs are
        lo, hi = st.median_interval(ours, 30, seed=int(rng.integers(1 << 31)), resamples=2000)
        hits += lo <= np.median(theirs) <= hi
        ilo, ihi = st.iqm_ci(ours, seed=1, resamples=2000)
        iqm_hits += ilo <= np.median(theirs) <= ihi
    assert 0.92 <= hits / trials <= 0.98, hits / trials
    assert iqm_hits / trials < 0.9, "the IQM interval answers another question"
    assert np.isnan(st.median_interval(np.arange(4.0))[0]) and np.isnan(st.iqm_ci(np.arange(4.0))[0])


def test_arm_frequencies_count_the_runs_that_never_chose_an_arm():
    arms = pd.DataFrame({"task": "t", "variant": "bandit", "seed": [0, 1], "arm": [0, 1], "count": [10, 2]})
    freq = st.arm_frequencies(arms, 3).set_index("arm")["mean"]
    assert freq.tolist() == [5.0, 1.0, 0.0]


def test_smallest_reachable_p_and_per_run_median_aggregate():
    assert st.min_p(3, 3) == pytest.approx(0.1) and st.min_p(2, 2) == pytest.approx(1 / 3) and st.min_p(1, 1) == 1.0
    scores = pd.DataFrame(
        {"task": "t", "variant": "v", "seed": 0, "set": "train", "morph_index": [0, 1, 2], "score": [1.0, 2.0, 9.0]}
    )
    assert st.per_run(scores, "mean").iloc[0]["score"] == 4.0
    assert st.per_run(scores, "median").iloc[0]["score"] == 2.0


def test_a_report_on_an_empty_or_foreign_directory_fails_early(tmp_path, capsys):
    with pytest.raises(RunDirError, match="not a morphgen experiment directory .no experiment.json"):
        report.build(tmp_path)
    store.write_spec(tmp_path, experiment.spec_from_dict(SPEC).to_dict())
    with pytest.raises(RunDirError, match="has no scored runs yet .no scores.csv"):
        report.build(tmp_path)
    assert cli_main(["report", str(tmp_path / "nowhere")]) == 2
    assert "not a morphgen experiment directory" in capsys.readouterr().err
    assert not (tmp_path / "report").exists()


def test_settings_the_store_and_analysis_load_neither_torch_nor_the_training_loop():
    import subprocess
    import sys

    code = "import sys, morphgen.config, morphgen.store, morphgen.analysis.report, morphgen.experiment.spec\n"
    code += "print(sorted(m for m in sys.modules if m.split('.')[0] in "
    code += "('torch', 'evotorch', 'ray') or m in "
    code += "('morphgen.evolution.trainer', 'morphgen.evolution.training', 'morphgen.evolution.searcher', "
    code += "'morphgen.experiment.launch')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_labels_that_look_like_formulas_or_html_stay_text_in_the_reports_files():
    from morphgen.analysis import page, stats

    frame = pd.DataFrame({"variant": ["=HYPERLINK(1)", "ok", "-x", "<b>"], "median": [-1.5, 2.0, 3.0, 4.0]})
    text = stats.csv_bytes(frame).decode()
    assert "\n'=HYPERLINK(1),-1.5\n" in text and "\n'-x,3.0\n" in text and "\nok,2.0\n" in text
    md = page.markdown(page.Page("<i>exp</i>", "1 of 1 runs scored", [], ["<b> beats ok"], [("t", frame)], [], {}, {}))
    assert "<b>" not in md and "<i>" not in md and "&lt;b&gt;" in md


@pytest.mark.slow
def test_the_report_aggregates_each_run_as_its_spec_says(tiny, tmp_path):
    exp = _as(tiny, tmp_path / "medians", "medians", {"aggregate": "median"})
    page = report.build(exp).read_text()
    per_run = pd.read_csv(exp / "report" / "per-run.csv")
    expected = st.per_run(pd.read_csv(exp / "scores.csv"), "median")
    assert np.allclose(per_run["score"], expected["score"]) and not np.allclose(
        per_run["score"], st.per_run(pd.read_csv(exp / "scores.csv"), "mean")["score"]
    )
    assert "is its median over the set&#x27;s morphologies" in page and "aggregate = &#x27;median&#x27;" in page


def _claim_pairs(task, set_name, groups):
    runs = pd.DataFrame(
        [
            {"mode": "validation", "task": task, "set": set_name, "variant": v, "seed": k, "score": float(x)}
            for v, xs in groups.items()
            for k, x in enumerate(xs)
        ]
    )
    return {"mean": st.pairwise(runs)}


def test_a_verdict_follows_its_p_when_tied_scores_make_it_significant():
    cell = lambda t: t[(t["task"] == "walker2d") & (t["set"] == "test")].iloc[0]  # noqa: E731
    tied = cell(
        paper.claims_table("paper:mab", _claim_pairs("walker2d", "test", {"bandit": [0] * 3, "random": [1] * 3}))
    )
    assert tied["p"] < 0.05 and tied["min_p"] >= 0.05, "ties reach below the untied floor"
    assert tied["verdict"] == "agree" and tied["ours"] == "significant, bandit better"
    lone = {"bandit": [0], "random": [1] * 10}
    one = cell(paper.claims_table("paper:mab", _claim_pairs("walker2d", "test", lone)))
    assert one["p"] < 0.05 and one["verdict"] == "agree"


def test_every_claim_is_a_row_and_a_missing_variant_says_so():
    rng = np.random.default_rng(0)
    four = {v: rng.normal(size=5) for v in ("random", "uniform", "gaussian", "cauchy")}
    table = paper.claims_table("paper:heterogeneity", _claim_pairs("bipedal", "test", four))
    assert len(table) == len(paper.reported_claims("paper:heterogeneity")), "no claim vanishes"
    missing = table[table["verdict"].str.startswith("not run")]
    with_beta = paper.reported_claims("paper:heterogeneity").eval("a == 'beta' or b == 'beta'")
    assert set(missing["verdict"]) >= {"not run (beta missing)"} and with_beta.sum() <= len(missing)


def test_a_claim_finds_its_variant_by_schedule_where_the_label_differs():
    groups = {"my-bandit": np.arange(10.0), "random": np.arange(10.0) + 100}
    pairs = _claim_pairs("walker2d", "test", groups)
    table = paper.claims_table("paper:mab", pairs, {"my-bandit": "bandit", "random": "random"})
    row = table[(table["task"] == "walker2d") & (table["set"] == "test")].iloc[0]
    assert row["verdict"] == "agree" and row["matched_by"] == "schedule: variant 'my-bandit' runs bandit"
    other = paper.claims_table("paper:mab", pairs, {"my-bandit": "bandit (other settings)", "random": "random"})
    assert other[(other["task"] == "walker2d") & (other["set"] == "test")].iloc[0]["verdict"] == (
        "not run (bandit missing)"
    )


@pytest.mark.parametrize(("n", "quoted"), [(4, 0.10), (5, 0.13), (10, 0.33), (30, 0.83)])
def test_power_at_a_large_effect_matches_an_independent_simulation(n, quoted):
    from morphgen.analysis import power as pw

    rng = np.random.default_rng(99)
    shift = np.sqrt(2) * sps.norm.ppf(0.71)
    x, y = rng.normal(size=(4000, n)), rng.normal(size=(4000, n)) + shift
    simulated = float((sps.mannwhitneyu(x, y, alternative="two-sided", axis=1).pvalue < 0.05).mean())
    assert abs(pw.power(n, n) - simulated) < 0.025 and abs(pw.power(n, n) - quoted) < 0.03
    assert pw.power(3, 3) == 0.0 and np.isnan(pw.detectable_a12(3, 3)), "3 vs 3 can never reach p < 0.05"
    assert pw.runs_needed(0.71) == 29 and pw.detectable_a12(30, 30) == pytest.approx(0.70, abs=0.02)


def test_p_is_never_printed_at_or_past_the_threshold_it_is_under_and_no_minus_zero():
    assert st.format_p(0.0496) == "0.0496" and st.format_p(0.00996) == "0.00996"
    assert st.format_p(0.000996) == "9.96e-04" and st.format_p(0.05) == "0.050" and st.format_p(0.004) == "0.004"
    assert st.cell_text(-0.004) == "-0.004" and st.cell_text(-0.0) == "0.00" and st.cell_text(-756.756) == "-756.76"


def test_a_family_of_one_pair_says_it_is_uncorrected():
    two = _claim_pairs("bipedal", "test", {"a": [1, 2, 3], "b": [4, 5, 6]})["mean"]
    three = _claim_pairs("bipedal", "test", {"a": [1, 2, 3], "b": [4, 5, 6], "c": [7, 8, 9]})["mean"]
    assert set(two["correction"]) == {"uncorrected (one comparison)"} and (two["p_holm"] == two["p"]).all()
    assert set(three["correction"]) == {"Holm over 3 pairs"}


def test_nan_scores_are_refused_at_the_api_naming_where():
    from morphgen.errors import ConfigError

    with pytest.raises(ConfigError, match=r"pairwise: score nan at position 1 is not a finite number"):
        _claim_pairs("bipedal", "test", {"a": [1, np.nan, 3], "b": [4, 5, 6]})
    with pytest.raises(ConfigError, match="a12: score nan"):
        st.a12(np.array([np.nan, 1.0]), np.array([0.0, 2.0]))
    with pytest.raises(ConfigError, match="per_run: score inf"):
        st.per_run(pd.DataFrame({"task": "t", "variant": "v", "seed": 0, "set": "test", "morph_index": 0,
                                 "score": [np.inf]}))  # fmt: skip


def test_bimodal_scores_are_told_apart_and_their_interval_coverage_is_what_the_page_says():
    rng = np.random.default_rng(5)
    learned_or_failed = rng.normal(size=30) + 5.0 * (np.arange(30) % 2)
    assert paper.shape_of(learned_or_failed) == "bimodal" and paper.shape_of(rng.normal(size=30)) == "normal"
    assert paper.interval_coverage(10, "bimodal") < 0.8 < paper.interval_coverage(10, "normal")


@pytest.mark.slow
def test_the_replication_interval_covers_bimodal_scores_as_often_as_the_page_says_at_10_runs():
    rng = np.random.default_rng(2025)
    trials, hits = 1500, 0
    for _ in range(trials):
        ours = rng.normal(0, 1, 10) + 5.0 * rng.integers(0, 2, 10)
        theirs = rng.normal(0, 1, 30) + 5.0 * rng.integers(0, 2, 30)
        lo, hi = st.median_interval(ours, 30, seed=int(rng.integers(1 << 31)), resamples=2000)
        hits += lo <= np.median(theirs) <= hi
    expected = paper.interval_coverage(10, "bimodal")
    assert abs(hits / trials - expected) <= 0.03, (hits / trials, expected)


def test_report_out_refuses_a_directory_of_other_files_or_inside_a_run_and_writes_nothing_there(tiny, tmp_path):
    from morphgen.errors import ConfigError

    mine = tmp_path / "u"
    mine.mkdir()
    (mine / "summary.csv").write_text("mine\n")
    with pytest.raises(ConfigError, match=r"report --out .*u holds files no report wrote \(summary.csv\)"):
        report.build(tiny, mine)
    assert (mine / "summary.csv").read_text() == "mine\n", "the user's file is untouched"
    run = next((tiny / "runs").glob("*/*/seed-0"))
    before = sorted(p.name for p in run.iterdir())
    for inside in (run, run / "report"):
        with pytest.raises(ConfigError, match="is inside the run directory"):
            report.build(tiny, inside)
    assert sorted(p.name for p in run.iterdir()) == before, "nothing written into the run directory"


@pytest.mark.slow
def test_report_out_may_be_new_or_an_earlier_report_s_and_the_experiment_s_own_report_needs_no_marker(tiny, tmp_path):
    fresh = tmp_path / "fresh"
    report.build(tiny, fresh)
    assert (fresh / store.REPORT_MARKER).exists()
    report.build(tiny, fresh)  # an earlier report's directory is refreshed
    (tiny / store.REPORT / store.REPORT_MARKER).unlink(missing_ok=True)
    report.build(tiny)  # the experiment's own report/, even one made before the marker existed


def test_reading_the_paper_s_tables_leaves_no_file_open():
    import gc
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ResourceWarning)  # an unclosed handle warns as it is freed
        for compare in ("paper:mab", "paper:heterogeneity"):
            assert len(paper.reported_claims(compare)) and len(paper.reported_medians(compare))
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


def _chromium() -> tuple[str | None, str | None]:
    """Debian's Chromium and its driver, where installed."""
    browser = next((p for n in ("chromium", "chromium-browser") if (p := shutil.which(n))), None)
    return browser, shutil.which("chromedriver")


@pytest.mark.browser
def test_the_report_opens_in_a_real_browser_offline_with_every_image_and_table_and_prints(tiny, tmp_path):
    import base64

    browser, driver_path = _chromium()
    if browser is None or driver_path is None:
        pytest.skip("no Chromium here: apt-get install chromium chromium-driver (.ci/run installs them)")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium comes with the dev extra")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        options.add_argument(flag)
    options.add_argument("--host-resolver-rules=MAP * ~NOTFOUND")  # offline: no host name resolves
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    out = tmp_path / "report"
    index = report.build(tiny, out)
    driver = webdriver.Chrome(service=Service(driver_path), options=options)
    try:
        driver.get(index.as_uri())
        events = [json.loads(entry["message"])["message"] for entry in driver.get_log("performance")]
        failed = [e["params"] for e in events if e["method"] == "Network.loadingFailed"]
        assert not failed, failed
        errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not errors, errors
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.alt, i.complete ? i.naturalWidth : 0])"
        )
        assert images and all(width > 0 for _, width in images), "every image decodes"
        assert len(images) == len(list(out.glob("*.png"))), "every figure the report wrote is on the page"
        shown = [f for f in out.glob("*.csv") if f.name != "per-run.csv" and len(pd.read_csv(f))]
        assert driver.execute_script("return document.querySelectorAll('table').length") == len(shown)
        pdf = base64.b64decode(driver.print_page())
        assert pdf.startswith(b"%PDF") and len(pdf) > 10_000, "it prints"
    finally:
        driver.quit()


def test_a_number_judged_against_a_level_is_never_printed_at_or_across_it_nor_as_minus_zero():
    from morphgen.analysis import power as pw
    from morphgen.schedules.feature_curriculum import FeatureCurriculum

    pair = pd.Series({"p": 0.2, "n_a": 28, "n_b": 28})
    assert paper.verdict(True, "a", pair, "a", 0.7954) == "inconclusive (power 0.795 at n = 28 vs 28)"
    assert st.cell_text(0.7954, "power") == "0.795" and st.cell_text(0.8004, "power") == "0.80"
    assert st.cell_text(0.4996, "q2") == "0.4996" and st.cell_text(-0.001, "q2") == "-0.001"
    effects = pd.DataFrame([{**dict.fromkeys(report.EFFECT_COLUMNS, 0.1), "q2": 0.4996, "reliable": False}])
    assert report._shown_effects(effects)["main"].iloc[0] == "withheld (Q2 0.4996 < 0.5)"
    curriculum = FeatureCurriculum(np.zeros(3), np.ones(3), np.random.default_rng(0).uniform(size=(36, 3)))
    curriculum.first, curriculum.fit_q2 = 0, 0.4996
    assert curriculum._fit_words() == "Q2 0.4996 poor"
    fit = type("Fit", (), {"q2": 0.4996})()
    title = figures._what({("walker2d", "a"): fit}, type("T", (), {"name": "walker2d"})())
    assert "Q2 0.4996" in title and pw.ADEQUATE == 0.8


def test_runs_needed_is_the_fewest_runs_at_which_the_verdicts_own_power_reaches_adequate_and_reads_as_a_count():
    from morphgen.analysis import power as pw

    for a12 in (0.71, 0.8, 0.9, 0.95, 0.29):
        n = pw.runs_needed(a12)
        assert isinstance(n, int) and pw.power(n, n, a12) >= pw.ADEQUATE > pw.power(n - 1, n - 1, a12), a12
    assert [pw.runs_needed(a) for a in (0.71, 0.8, 0.9, 0.95)] == [29, 14, 7, 5]
    table = paper.claims_table(
        "paper:mab", _claim_pairs("walker2d", "test", {"bandit": [0, 1, 2], "random": [1, 3, 4]})
    )
    shown = st.text_frame(table)["runs_needed"]
    assert not any(text.endswith(".00") for text in shown), list(shown)


def test_a_floor_note_never_says_no_difference_can_be_significant_where_tied_scores_made_one_so():
    tied = _claim_pairs("walker2d", "test", {"bandit": [0] * 3, "random": [1] * 3})["mean"]
    notes = report._floor_notes(tied)
    assert tied["p"].iloc[0] < 0.05 <= tied["min_p"].iloc[0]
    assert not any("no difference here can be significant" in line for line in notes), notes
    assert any("Tied scores took these pairs below that floor" in line and "bandit vs random" in line for line in notes)
    untied = _claim_pairs("walker2d", "test", {"bandit": [0, 1, 2], "random": [3, 4, 5]})["mean"]
    assert any("no difference here can be significant at 0.05" in line for line in report._floor_notes(untied))


@pytest.mark.parametrize("where", ["summary", "iqm", "iqm_ci", "median_interval", "shape_of"])
def test_a_nan_score_is_refused_by_every_summary_as_by_the_tests(where):
    runs = pd.DataFrame(
        {
            "mode": "fresh",
            "task": "bipedal",
            "variant": "a",
            "set": "test",
            "seed": range(6),
            "score": [1.0, 2, 3, 4, 5, np.nan],
        }
    )
    call = {
        "summary": lambda: st.summary(runs),
        "iqm": lambda: st.iqm(runs["score"]),
        "iqm_ci": lambda: st.iqm_ci(runs["score"]),
        "median_interval": lambda: st.median_interval(runs["score"]),
        "shape_of": lambda: paper.shape_of(runs["score"]),
    }[where]
    with pytest.raises(ConfigError, match=rf"{where}: score nan at position 5 is not a finite number"):
        call()


@pytest.mark.parametrize("n", [5, 10])
def test_the_shape_check_finds_half_learned_cells_at_small_n_as_often_as_the_page_says(n):
    rng = np.random.default_rng([n, 8])
    mixed = rng.normal(size=(600, n)) + 5.0 * rng.integers(0, 2, (600, n))
    found = np.mean([paper.shape_of(cell) == "bimodal" for cell in mixed])
    alarms = np.mean([paper.shape_of(cell) == "bimodal" for cell in rng.normal(size=(600, n))])
    assert abs(found - paper.BIMODAL_FOUND[n]) < 0.06 and found > 0.3, found
    assert abs(alarms - paper.SHAPE_FALSE_ALARM) < 0.04, alarms


def test_two_variants_running_the_paper_s_bandit_are_named_as_unmatched_not_missing():
    groups = {"bandit-a": np.arange(10.0), "bandit-b": np.arange(10.0) + 5, "random": np.arange(10.0) + 100}
    schedules_of = {"bandit-a": "bandit", "bandit-b": "bandit", "random": "random"}
    claims = paper.claims_table("paper:mab", _claim_pairs("walker2d", "test", groups), schedules_of)
    verdict = claims[(claims["task"] == "walker2d") & (claims["set"] == "test")].iloc[0]["verdict"]
    assert verdict.startswith("not matched (variants 'bandit-a' and 'bandit-b' both run bandit"), verdict
    assert "missing" not in verdict
    means = _claim_pairs("walker2d", "test", groups)["mean"].iloc[:0]
    runs = pd.DataFrame(
        [
            {"mode": "validation", "task": "walker2d", "variant": v, "seed": k, "set": "test", "score": float(x)}
            for v, xs in groups.items()
            for k, x in enumerate(xs)
        ]
    )
    medians = paper.median_table(
        "paper:mab", runs, runs, pd.DataFrame(columns=["task", "variant", "seed", "generation"]), 0, set(), schedules_of
    )
    row = medians[(medians["task"] == "walker2d") & (medians["schedule"] == "bandit") & (medians["set"] == "test")]
    assert row["paper_note"].iloc[0].startswith("not matched (variants 'bandit-a' and 'bandit-b'") and means.empty


def test_a_withheld_fit_draws_no_bars_in_the_effects_figure(tmp_path, monkeypatch):
    drawn = []
    monkeypatch.setattr(figures, "_save", lambda fig, out, name: drawn.append(fig) or out / f"{name}.png")
    task = tasks.spaced("walker2d", {"thigh_left": {}, "shin_left": {}, "foot": {}})
    rows = [
        {"task": "walker2d", "variant": v, "parameter": p, "main": 0.2, "main_low": 0.1, "main_high": 0.3,
         "total": 0.3, "total_low": 0.2, "total_high": 0.4, "unexplained": 0.1, "q2": q2, "degree": 3, "terms": 20,
         "reliable": q2 >= 0.5, "estimator": "chaos"}
        for v, q2 in (("withheld", 0.40), ("fitted", 0.9))
        for p in task.param_names
    ]  # fmt: skip
    figures.effects(pd.DataFrame(rows), task, tmp_path)
    withheld, fitted = drawn[0].axes[:2]
    assert not withheld.patches and "withheld (Q2 0.40 < 0.5)" in " ".join(t.get_text() for t in withheld.texts)
    assert len(fitted.patches) == 2 * len(task.param_names) + 1


def test_the_paper_presets_variants_stand_for_the_paper_s_schedules_under_the_authors_profile():
    for preset in ("paper-mab", "paper-scheduling", "paper-heterogeneity"):
        spec = experiment.load_spec(None, preset=preset)
        assert report._schedules_of(spec) == {label: label for label in spec.variants}, preset
    settings = {"schedule": {"name": "bandit", "gamma": 0.5}}
    base = tiny_spec()
    mine = experiment.spec_from_dict(
        {**base, "run": {**base["run"], "profile": "authors"}, "variants": {"bandit": settings}}
    )
    assert report._schedules_of(mine) == {"bandit": "bandit (other settings)"}
