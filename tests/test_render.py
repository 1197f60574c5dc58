"""Videos: real frames for every task, the episode the run scored, and clear errors that write nothing."""

import re

import numpy as np
import pytest
from PIL import Image

import morphgen
from morphgen import render, tasks
from morphgen.checks import ConfigError, RunDirError
from morphgen.cli import main as cli_main

try:
    render.choose_gl()
    GL = True
except render.RenderUnavailable:
    GL = False


def short_run(tmp_path, task, generations=2, max_steps=40):
    out = tmp_path / task
    data = {
        "task": task,
        "seed": 2,
        "generations": generations,
        "optimizer": {"popsize": 4},
        "evaluation": {"backend": "serial", "max_steps": max_steps},
    }
    morphgen.train(data, out=out, progress=False)
    return out


@pytest.mark.parametrize("task", tasks.names())
def test_a_clip_shows_the_episode_the_run_scored(tmp_path, task):
    if task != "bipedal" and not GL:
        pytest.skip("no offscreen OpenGL (apt-get install libosmesa6)")
    run = short_run(tmp_path, task)
    loaded = morphgen.load_run(run)
    generation = loaded.generalists[-1][0]
    grid = tasks.get(task).validation_grid()
    picks = [0, 35]
    clip = render.render(run, [grid[k] for k in picks], out=tmp_path / "clip.gif", generation=generation)
    row = loaded.generations.iloc[generation]
    for k, ret in zip(picks, clip.returns, strict=True):
        assert ret == -row[f"val_{k:02d}"], "the clip must replay the validation episode exactly"
    assert len(clip.frames) == max(clip.lengths) and all(1 <= n <= 40 for n in clip.lengths)
    with Image.open(tmp_path / "clip.gif") as gif:
        assert gif.n_frames == len(clip.frames)
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"), dtype=float)
    width = first.shape[1] // 2
    left, right = first[40:, :width], first[40:, width:]
    assert left.std() > 5 and right.std() > 5, "frames must not be blank"
    changed = (np.abs(left - right).max(axis=2) > 40).mean()
    assert changed > 0.002, f"two morphologies must look different ({changed:.1%} of pixels differ)"


def test_one_morphology_has_a_frame_per_step(tmp_path):
    run = short_run(tmp_path, "bipedal", max_steps=30)
    clip = render.render(run, [[8, 34]], out=tmp_path / "one.gif", steps=12)
    assert len(clip.frames) == clip.lengths[0] <= 12


def test_cli_render_and_mp4(tmp_path, capsys):
    run = short_run(tmp_path, "bipedal", max_steps=20)
    assert (
        cli_main(
            ["render", str(run), "--morphology", "5,20", "--morphology", "19,48", "--out", str(tmp_path / "c.gif")]
        )
        == 0
    )
    assert "frames, returns" in capsys.readouterr().out
    pytest.importorskip("imageio_ffmpeg")
    assert cli_main(["render", str(run), "--grid", "corners", "--steps", "10", "--out", str(tmp_path / "c.mp4")]) == 0
    assert (tmp_path / "c.mp4").read_bytes()[4:8] == b"ftyp"


def test_episode_replays_a_row_of_scores_csv(tmp_path):
    from morphgen import experiment

    spec = experiment.spec_from_dict(
        {
            "name": "r",
            "tasks": ["bipedal"],
            "seeds": [0],
            "run": {"generations": 2, "optimizer": {"popsize": 4}, "evaluation": {"max_steps": 30}},
            "variants": {"random": {"schedule": "random"}},
        }
    )
    scores = experiment.run_experiment(spec, tmp_path / "exp", jobs=1, progress=False)
    row = int(np.flatnonzero((scores["set"] == "test").to_numpy())[5])
    run = tmp_path / "exp/runs/bipedal/random/seed-0"
    clip = render.render(run, out=tmp_path / "e.gif", episode=row)
    assert clip.returns[0] == -scores.loc[row, "score"] and clip.lengths[0] == scores.loc[row, "steps"]


def test_bad_requests_are_clear_and_write_nothing(tmp_path):
    run = short_run(tmp_path, "bipedal", max_steps=10)
    with pytest.raises(ConfigError, match="leg_width"):
        render.render(run, [[99, 34]], out=tmp_path / "x.gif")
    with pytest.raises(ConfigError, match="must end in .gif or .mp4"):
        render.render(run, out=tmp_path / "x.avi")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "config.json").write_text((run / "config.json").read_text())
    with pytest.raises(RunDirError, match="has no generalist yet"):
        render.render(empty, out=tmp_path / "x.gif")
    assert not list(tmp_path.glob("x.*")) and not list(tmp_path.glob(".x.*"))


def test_render_takes_raw_weights_with_a_task(tmp_path):
    run = short_run(tmp_path, "bipedal", max_steps=20)
    weights = morphgen.load_run(run).final
    clip = render.render(weights, [[8, 34]], task="bipedal", out=tmp_path / "w.gif", steps=15)
    assert len(clip.frames) == clip.lengths[0] <= 15 and (tmp_path / "w.gif").exists()
    with pytest.raises(ConfigError, match="needs task="):
        render.render(weights, out=tmp_path / "v.gif")


def test_morphgen_render_can_be_called_again_and_again(tmp_path):
    weights = np.zeros(584)  # bipedal's 24-20-4 network
    for k in range(3):
        clip = morphgen.render(weights, [[8, 34]], task="bipedal", out=tmp_path / f"w{k}.gif", steps=4)
        assert len(clip.frames) == 4 and (tmp_path / f"w{k}.gif").exists()
    assert morphgen.render.filmstrip is render.filmstrip


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--steps", "0"], "--steps must be an integer >= 1, got 0"),
        (["--steps", "-1"], "--steps must be an integer >= 1, got -1"),
        (["--morphology", "8"], "--morphology takes 2 values .leg_width, leg_height., got \\[8.0\\]"),
        (["--morphology", "-5,34"], "morphology: .*leg_width"),
    ],
)
def test_render_arguments_are_checked_not_defaulted(tmp_path, capsys, args, match):
    run = short_run(tmp_path, "bipedal", max_steps=10)
    assert cli_main(["render", str(run), *args, "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(match, err), err
    assert not (tmp_path / "x.gif").exists()
