"""Videos: real frames for every task, the episode the run scored, and clear errors that write nothing."""

import re
import subprocess
import sys

import numpy as np
import pytest
from helpers import tiny_run, tiny_spec
from PIL import Image

import morphgen
from morphgen import tasks, videos
from morphgen.cli import main as cli_main
from morphgen.errors import ConfigError, RenderUnavailable, RunDirError

pytestmark = pytest.mark.render  # videos and filmstrips through the simulators' renderers

try:
    videos.choose_gl()
    GL = True
except RenderUnavailable:
    GL = False


def short_run(tmp_path, task, generations=2, max_steps=40, **extra):
    out = tmp_path / task
    data = tiny_run(
        task=task, seed=2, generations=generations, rollout={"backend": "serial", "max_steps": max_steps}, **extra
    )
    morphgen.train(data, out=out, progress=False)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("task", tasks.names())
def test_a_clip_shows_the_episode_the_run_scored(tmp_path, task):
    if task != "bipedal" and not GL:
        pytest.skip("no offscreen OpenGL (apt-get install libosmesa6)")
    run = short_run(tmp_path, task, controller={"hidden": 8})  # the humanoid's update at the default 20 takes seconds
    loaded = morphgen.load_run(run)
    generation = loaded.generalists[-1].generation
    grid = tasks.get(task).validation_set()
    picks = [0, 35]
    clip = videos.render(run, [grid[k] for k in picks], out=tmp_path / "clip.gif", generation=generation)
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
    clip = videos.render(run, [[8, 34]], out=tmp_path / "one.gif", steps=12)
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


@pytest.mark.slow
def test_episode_replays_a_row_of_scores_csv(tmp_path):
    from morphgen import experiment

    spec = experiment.spec_from_dict(tiny_spec(seeds=[0], variants=["random"]))
    scores = experiment.run_experiment(spec, tmp_path / "exp", jobs=1, progress=False)
    row = int(np.flatnonzero((scores["set"] == "test").to_numpy())[5])
    run = tmp_path / "exp/runs/bipedal/random/seed-0"
    clip = videos.render(run, out=tmp_path / "e.gif", episode=row)
    assert clip.returns[0] == -scores.loc[row, "score"] and clip.lengths[0] == scores.loc[row, "steps"]


def test_bad_requests_are_clear_and_write_nothing(tmp_path):
    run = short_run(tmp_path, "bipedal", max_steps=10)
    with pytest.raises(ConfigError, match="leg_width"):
        videos.render(run, [[99, 34]], out=tmp_path / "x.gif")
    with pytest.raises(ConfigError, match="must end in .gif or .mp4"):
        videos.render(run, out=tmp_path / "x.avi")
    with pytest.raises(ConfigError, match=r"--out .*p.gif: its directory .*nowhere/dir does not exist"):
        videos.render(run, out=tmp_path / "nowhere" / "dir" / "p.gif")
    assert not (tmp_path / "nowhere").exists(), "no directory made unasked"
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "config.json").write_text((run / "config.json").read_text())
    with pytest.raises(RunDirError, match="has no generalist yet"):
        videos.render(empty, out=tmp_path / "x.gif")
    assert not list(tmp_path.glob("x.*")) and not list(tmp_path.glob(".x.*"))


def test_render_takes_raw_weights_with_a_task(tmp_path):
    run = short_run(tmp_path, "bipedal", max_steps=20)
    weights = morphgen.load_run(run).final
    clip = videos.render(weights, [[8, 34]], task="bipedal", out=tmp_path / "w.gif", steps=15)
    assert len(clip.frames) == clip.lengths[0] <= 15 and (tmp_path / "w.gif").exists()
    with pytest.raises(ConfigError, match="needs task="):
        videos.render(weights, out=tmp_path / "v.gif")


def test_morphgen_render_can_be_called_again_and_again(tmp_path):
    weights = np.zeros(584)  # bipedal's 24-20-4 network
    for k in range(3):
        clip = morphgen.render(weights, [[8, 34]], task="bipedal", out=tmp_path / f"w{k}.gif", steps=4)
        assert len(clip.frames) == 4 and (tmp_path / f"w{k}.gif").exists()


def test_the_old_module_morphgen_render_still_works_as_a_module_and_as_a_call_with_warnings(tmp_path):
    code = (
        "import warnings, numpy as np, morphgen\n"
        "from morphgen import videos\n"
        "with warnings.catch_warnings(record=True) as said:\n"
        "    warnings.simplefilter('always')\n"
        "    from morphgen import render\n"
        "    assert render.choose_gl is videos.choose_gl\n"  # the module's names, as before
        "    from morphgen.render import filmstrip\n"
        "    import morphgen.render as old\n"
        "    assert filmstrip is videos.filmstrip and old is render is morphgen.render\n"
        "    clip = morphgen.render(np.zeros(584), [[8, 34]], task='bipedal', out='w.gif', steps=2)\n"
        "assert len(clip.frames) == 2\n"
        "print(sorted({str(w.message) for w in said if 'morphgen' in str(w.message)}))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(
        [
            "module morphgen.render is now morphgen.videos",
            "morphgen.render.choose_gl is now morphgen.videos.choose_gl",
            "morphgen.render.filmstrip is now morphgen.videos.filmstrip",
        ]
    ), "the call warns of nothing; each of the old module's names warns"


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


@pytest.mark.slow
@pytest.mark.skipif(not GL, reason="no offscreen OpenGL (apt-get install libosmesa6)")
def test_an_unusable_mujoco_gl_is_one_line_and_the_report_notes_the_missing_filmstrip(tmp_path):
    import os
    import subprocess
    import sys

    from morphgen import experiment

    spec = experiment.spec_from_dict(tiny_spec(tasks=["walker2d"], seeds=[0], variants=["random"]))
    exp = tmp_path / "exp"
    experiment.run_experiment(spec, exp, progress=False)
    run = exp / "runs/walker2d/random/seed-0"

    def cli(gl, *args):
        env = {**os.environ, "MUJOCO_GL": gl}
        return subprocess.run([sys.executable, "-m", "morphgen.cli", *args], capture_output=True, text=True, env=env)

    bogus = cli("bogus", "render", str(run), "--out", str(tmp_path / "c.gif"))
    assert bogus.returncode == 2 and bogus.stderr.count("\n") == 1, bogus.stderr
    assert "task 'walker2d': its entry point 'morphgen.tasks.walker2d:TASK' cannot be loaded" in bogus.stderr
    report = cli("glfw", "report", str(exp))  # no display here: GLFW cannot start
    assert report.returncode == 0, report.stderr
    page = (exp / "report/index.html").read_text()
    assert "No filmstrip of walker2d (random, seed 0): cannot render here with MUJOCO_GL=glfw" in page
    assert "Figures" in page and not (exp / "report/film-walker2d.png").exists()


def _body_mask(env) -> np.ndarray:
    """Which pixels of the env's picture are the body: the picture against one with the body hidden
    (shadows and reflections off, so only the body itself differs)."""
    import mujoco

    env.render()
    scene = env.unwrapped.mujoco_renderer.viewer.scn
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    model = env.unwrapped.model
    with_body = env.render().astype(int)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    alpha = model.geom_rgba[:, 3].copy()
    model.geom_rgba[np.arange(model.ngeom) != floor, 3] = 0.0
    without = env.render().astype(int)
    model.geom_rgba[:, 3] = alpha
    return np.abs(with_body - without).sum(axis=2) > 30


@pytest.mark.skipif(not GL, reason="no offscreen OpenGL (apt-get install libosmesa6)")
@pytest.mark.parametrize("task", ["walker2d", "ant"])
def test_every_corner_body_is_whole_in_its_tile_and_the_walker_is_filmed_from_the_side(task):
    width, height = videos.TILE
    label = 26  # rows the frame's label covers
    t = tasks.get(task)
    for morphology in videos._morphologies(t, "corners"):
        env = videos.filming_env(t, morphology, videos.TILE, {})
        env.reset(seed=0)
        if task == "walker2d":  # mid-stride: one thigh forward, the other back
            qpos = env.unwrapped.data.qpos.copy()
            qpos[3], qpos[6] = 0.6, -0.6
            env.unwrapped.set_state(qpos, np.zeros_like(env.unwrapped.data.qvel))
        rows, cols = np.nonzero(_body_mask(env))
        env.close()
        assert len(rows), f"{task} {morphology}: no body in the picture"
        top, bottom, left, right = rows.min(), rows.max(), cols.min(), cols.max()
        where = f"{task} {morphology}: body in rows {top}-{bottom}, columns {left}-{right} of {width}x{height}"
        assert top > label and bottom < height - 2 and left > 2 and right < width - 2, where
        assert right - left > width / 8, f"{where}: seen edge-on, the gait cannot be seen"
        assert bottom - top > height / 4, f"{where}: too small to see"
