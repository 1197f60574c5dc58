"""Videos of a stored controller: a generalist walking on any morphologies, headless, as GIF or MP4.

The episode shown is one the run itself scored: the same reset seed, step cap, environment
settings and network as the validation at that generation (or, inside an experiment, as a row of
``scores.csv``), so the return on a clip equals minus the score recorded for it.

MuJoCo tasks render offscreen through OSMesa (Debian ``libosmesa6``) or EGL, whichever is found;
bipedal through gymnasium's own ``rgb_array`` (pygame, no display needed).
"""

from __future__ import annotations

import ctypes.util
import io
import itertools
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from morphgen import config as cfgmod
from morphgen import tasks
from morphgen.core import seeds as seedmod
from morphgen.errors import ConfigError, RenderUnavailable, RunDirError
from morphgen.store import SCORES, SPEC, load_run, read_scores, read_spec, run_path, write_atomic

FORMATS = (".gif", ".mp4")
TILE = (320, 240)  # width, height of one morphology's picture
FILM_FRAME = (150, 200)
"""Width, height of one frame of a filmstrip: taller than wide, as a standing body is."""
FILM_RENDER = {"opengl": (640, 480), "pygame": (600, 400)}
"""The picture a filmstrip's frame is cut from, by the task's renderer (bipedal's is gymnasium's own size)."""
FILM_FILL = 0.8
"""The share of a frame's height (or width) the body's bounding box takes in a filmstrip."""
FILM_BAND = 22
"""Pixels above each row of a filmstrip for its label."""
ABBREVIATIONS = (("_right", "_r"), ("_left", "_l"), ("terrain_roughness", "roughness"))
"""How a filmstrip's label shortens a parameter's name."""


def choose_gl() -> str:
    """Pick MuJoCo's offscreen GL (respecting MUJOCO_GL if set) before mujoco is imported."""
    chosen = os.environ.get("MUJOCO_GL")
    if chosen is None:
        for name, lib in (("osmesa", "OSMesa"), ("egl", "EGL")):
            if ctypes.util.find_library(lib):
                chosen = name
                break
        else:
            raise RenderUnavailable(
                "MuJoCo cannot render without a display here: install OSMesa (Debian/Ubuntu: "
                "`apt-get install libosmesa6`) or EGL (`apt-get install libegl1`), or set MUJOCO_GL"
            )
        os.environ["MUJOCO_GL"] = chosen
    os.environ.setdefault("PYOPENGL_PLATFORM", chosen if chosen in ("osmesa", "egl") else "")
    return chosen


@dataclass
class Clip:
    """What was rendered: the frames and, per morphology, its return and episode length; with
    ``boxes``, where the first morphology's body is in each frame (``robot_box``; None where its
    environment cannot say)."""

    frames: list[np.ndarray]
    returns: list[float]
    lengths: list[int]
    boxes: list[tuple[float, float, float, float] | None] | None = None


def _plan(config: cfgmod.RunConfig | dict[str, Any]) -> cfgmod.RunConfig:
    """A run's plan: as given, or read back from its ``config.json`` (``config.of_run``)."""
    return config if isinstance(config, cfgmod.RunConfig) else cfgmod.of_run(config)


def episode_seed(
    config: cfgmod.RunConfig | dict[str, Any], generation: int, morphology: np.ndarray, episode: int = 0
) -> int:
    """The reset seed the run (its plan, or its ``config.json``) used for ``morphology``: its validation
    seed at ``generation`` if it is a validation morphology, else its scoring seed (training grid
    first, then test set), else 0."""
    plan = _plan(config)
    task, rollout = plan.spaced, plan.rollout
    played = seedmod.validation_seed_of(
        rollout.validation_seeds,
        plan.seed,
        generation,
        task.validation_set(),
        rollout.episode_seeds == "shared",
        morphology,
    )
    if played is not None:
        return played
    for set_name, grid in (("train", task.train_set()), ("test", task.test_set())):
        hit = np.flatnonzero(np.all(np.isclose(grid, morphology), axis=1))
        if len(hit):
            return int(seedmod.scoring_seeds(set_name, hit[:1], np.array([episode]))[0])
    return 0


def rollout_frames(
    config: cfgmod.RunConfig | dict[str, Any],
    weights: np.ndarray,
    morphologies: Sequence[np.ndarray],
    seeds: Sequence[int],
    steps: int | None = None,
    size: tuple[int, int] = TILE,
    labelled: bool = True,
) -> Clip:
    """Run one episode per morphology (a point of the run's space) exactly as the run did, keeping a
    tiled frame per step, labelled with the body, return and step (``labelled``) or bare, with
    where the first body is in it (``Clip.boxes``)."""
    from PIL import Image, ImageDraw

    plan = _plan(config)
    task = plan.spaced
    bodies = [task.full(m) for m in morphologies]
    cap = min(steps or plan.rollout.max_steps, plan.rollout.max_steps)
    policy = plan.network.policy(np.asarray(weights, dtype=np.float64)[None, :])
    envs = [filming_env(task, body, size, plan.env) for body in bodies]
    try:
        obs = [env.reset(seed=int(s))[0] for env, s in zip(envs, seeds, strict=True)]
        _check_renders(envs[0])
        returns = [0.0] * len(envs)
        lengths = [0] * len(envs)
        last: list[Image.Image | None] = [None] * len(envs)
        frames, boxes = [], []
        for t in range(1, cap + 1):
            if all(lengths):
                break
            for k, env in enumerate(envs):
                if lengths[k]:
                    continue
                policy.obs[0, 0] = obs[k]
                obs[k], reward, terminated, truncated, _ = env.step(policy.act(1)[0])
                returns[k] += reward
                if terminated or truncated or t == cap:
                    lengths[k] = t
                drawn = Image.fromarray(np.ascontiguousarray(env.render())).convert("RGB")
                if k == 0:
                    boxes.append(_scaled(getattr(env, "robot_box", lambda: None)(), drawn.size, size))
                picture = drawn.resize(size)
                if labelled:
                    draw = ImageDraw.Draw(picture)
                    draw.rectangle((0, 0, size[0], 26), fill=(255, 255, 255))
                    draw.text((4, 2), f"{task.describe(bodies[k])}\nreturn {returns[k]:.2f} (step {t})", fill=(0, 0, 0))
                last[k] = picture
            strip = Image.new("RGB", (size[0] * len(envs), size[1]), "white")
            for k, picture in enumerate(last):
                strip.paste(picture, (k * size[0], 0))
            frames.append(np.asarray(strip))
    finally:
        for env in envs:
            env.close()
    return Clip(frames, returns, lengths, boxes)


def _scaled(box: tuple[float, float, float, float] | None, drawn: tuple[int, int], size: tuple[int, int]):
    """``box`` (pixels of a picture ``drawn`` big) in a picture resized to ``size``."""
    if box is None:
        return None
    sx, sy = size[0] / drawn[0], size[1] / drawn[1]
    return box[0] * sx, box[1] * sy, box[2] * sx, box[3] * sy


def filming_env(task: tasks.Task, morphology: np.ndarray, size: tuple[int, int], settings: dict) -> Any:
    """The task's environment at ``morphology`` (with the run's ``settings``), rendering ``size`` pictures
    through the task's camera, which its model places for that body."""
    extra: dict[str, Any] = {}
    if task.renderer == "opengl":
        choose_gl()
        extra = {"width": size[0], "height": size[1]}
    if task.camera is not None:
        extra["camera_name"] = task.camera
    return task.make_env(morphology=morphology, render_mode="rgb_array", **extra, **settings)


def _check_renders(env: Any) -> None:
    """RenderUnavailable, in one line, if this machine's OpenGL cannot draw ``env``."""
    with warnings.catch_warnings(record=True) as said:  # GLFW warns before it fails: said in the one line
        warnings.simplefilter("always")
        try:
            env.render()
            failed = None
        except Exception as exc:  # MuJoCo's GL backends fail in many ways (FatalError, GLFW, PyOpenGL)
            failed = exc
    if failed is not None:
        reason = "; ".join([*(str(w.message) for w in said[:1]), f"{type(failed).__name__}: {failed}"])
        reason = reason.splitlines()[0]
        raise RenderUnavailable(
            f"cannot render here with MUJOCO_GL={os.environ.get('MUJOCO_GL', '(unset)')} ({reason}); unset "
            "MUJOCO_GL or set it to osmesa (apt-get install libosmesa6) or egl (apt-get install libegl1)"
        ) from None


def _encode(frames: list[np.ndarray], suffix: str, fps: int) -> bytes:
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
        return buf.getvalue()
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RenderUnavailable("MP4 needs imageio-ffmpeg: pip install 'morphgen[video]' (or write a .gif)") from None
    import tempfile

    height, width = frames[0].shape[:2]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "clip.mp4"
        writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps, macro_block_size=1, quality=7)
        writer.send(None)
        for frame in frames:
            writer.send(np.ascontiguousarray(frame))
        writer.close()
        return path.read_bytes()


def _morphologies(task: tasks.Task, morphologies: object) -> list[np.ndarray]:
    if isinstance(morphologies, str):
        grids = {"corners": _corners(task), "train": task.train_set(), "test": task.test_set()}
        if morphologies not in grids:
            raise ConfigError(f"--grid must be one of {', '.join(grids)}, got {morphologies!r}")
        return list(grids[morphologies])
    out = []
    names = task.param_names
    for m in morphologies:  # type: ignore[union-attr]
        if m is not None and not isinstance(m, dict) and len(m) != len(task.varied):
            raise ConfigError(f"--morphology takes {len(task.varied)} values ({', '.join(names)}), got {m!r}")
        for key in m if isinstance(m, dict) else ():
            if key in task.all_names and key not in names:
                raise ConfigError(f"morphology: {key!r} does not vary in the run's space; allowed: {', '.join(names)}")
        try:
            body = task.morphology(m if m is None or isinstance(m, dict) else dict(zip(names, m, strict=True)))
        except ValueError as exc:
            raise ConfigError(f"morphology: {exc}") from None
        out.append(np.array([body[task.all_names.index(n)] for n in names]))
    return out


def _corners(task: tasks.Task) -> np.ndarray:
    """The outer box's corners, parameter 1 changing fastest."""
    return np.array([c[::-1] for c in itertools.product(*(p.outer for p in reversed(task.varied)))])


def render(
    run_or_weights: str | Path | np.ndarray,
    morphologies: object = None,
    *,
    out: str | Path,
    task: str | None = None,
    generation: int | None = None,
    steps: int | None = None,
    fps: int = 30,
    episode: int | None = None,
) -> Clip:
    """Render a controller on ``morphologies`` (a list, or "corners" | "train" | "test"; default: the
    task's default body) to ``out`` (.gif or .mp4).

    ``run_or_weights``: a run directory (its final generalist, or G's member from ``generation``;
    ``episode`` replays row ``episode`` of the experiment's ``scores.csv``), or a weight vector with
    ``task`` (the default settings of that task). Nothing is written unless the whole clip is made.
    """
    out = Path(out)
    if out.suffix not in FORMATS:
        raise ConfigError(f"--out must end in {' or '.join(FORMATS)}, got {out.name!r}")
    if not out.parent.is_dir():
        raise ConfigError(f"--out {out}: its directory {out.parent} does not exist; create it first")
    if fps < 1:
        raise ConfigError(f"--fps must be an integer >= 1, got {fps}")
    if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps < 1):
        raise ConfigError(f"--steps must be an integer >= 1, got {steps!r}")
    if isinstance(run_or_weights, np.ndarray):
        if task is None:
            raise ConfigError("render(weights, ...) needs task=; a run directory knows its own")
        plan = cfgmod.plan({"task": task})
        generation, weights = 0, run_or_weights
    else:
        loaded = load_run(run_or_weights)
        if not loaded.generalists:
            raise RunDirError(f"{run_or_weights} has no generalist yet (no generation has finished)")
        plan = cfgmod.of_run(loaded.config)
        if generation is None:
            generation, _, weights = loaded.generalists[-1]
        else:
            members = {m.generation: m.weights for m in loaded.generalists}
            if generation not in members:
                raise ConfigError(
                    f"--generation {generation} added nothing to G; members: {', '.join(map(str, members))}"
                )
            weights = members[generation]
    weights = _checked_weights(weights, plan)
    if episode is not None:
        morphs, seeds = _score_row(Path(run_or_weights), plan.spaced, episode)
    else:
        morphs = _morphologies(plan.spaced, [None] if morphologies is None else morphologies)
        seeds = [episode_seed(plan, generation, m) for m in morphs]
    clip = rollout_frames(plan, weights, morphs, seeds, steps)
    write_atomic(out, _encode(clip.frames, out.suffix, fps))
    return clip


def _checked_weights(weights: np.ndarray, plan: cfgmod.RunConfig) -> np.ndarray:
    """The controller's weights as one finite vector of the run's network size; ConfigError otherwise."""
    n = plan.network.n_weights
    weights = np.asarray(weights, dtype=float)
    if weights.shape != (n,) or not np.isfinite(weights).all():
        raise ConfigError(
            f"weights must be {n} finite numbers (the {plan.task} network's), got shape {weights.shape}"
            + ("" if np.isfinite(weights).all() else " with values that are not finite")
        )
    return weights


def _score_row(run: Path, task: tasks.Task, row: int) -> tuple[list[np.ndarray], list[int]]:
    exp = run.parent.parent.parent.parent
    scores_path = exp / SCORES
    if not (exp / SPEC).exists() or not scores_path.exists():
        raise ConfigError(f"--episode replays a row of scores.csv; {run} is not in a scored experiment")
    import pandas as pd

    scores = read_scores(scores_path)
    if not 0 <= row < len(scores):
        raise ConfigError(f"--episode must be a row of {scores_path} (0-{len(scores) - 1}), got {row}")
    r = scores.iloc[row]
    spec = read_spec(exp)
    if run != exp / run_path(r["task"], r["variant"], r["seed"]) or spec.get("format") is None:
        raise ConfigError(f"row {row} of {scores_path} is run {r['task']}/{r['variant']}/seed-{r['seed']}, not {run}")
    morph = np.array([r[name] for name in task.param_names], dtype=float)
    if "reset_seed" in r and not pd.isna(r["reset_seed"]):
        return [morph], [int(r["reset_seed"])]
    seed = seedmod.scoring_seeds(r["set"], np.array([r["morph_index"]]), np.array([r["episode"]]))[0]
    return [morph], [int(seed)]


def filmstrip(
    run: str | Path,
    morphologies: Sequence[np.ndarray],
    out: str | Path,
    frames: int = 6,
    steps: int = 120,
    labels: Sequence[str] | None = None,
) -> Path:
    """A still: ``frames`` evenly spaced moments of the final generalist's first ``steps`` steps on each
    morphology, one row each. Each frame is cut around the body so that it takes ``FILM_FILL`` of the
    frame, at one scale along a row (a body that falls is seen falling); each row's label
    (``labels``, default ``film_label``) stands in a band above it in a font fitted to the row, and
    each frame says its step."""
    from PIL import Image, ImageDraw

    loaded = load_run(run)
    plan = cfgmod.of_run(loaded.config)
    task = plan.spaced
    generation, _, weights = loaded.generalists[-1]
    labels = list(labels) if labels is not None else [film_label(task, m) for m in morphologies]
    width, height = FILM_FRAME[0] * frames, FILM_FRAME[1]
    size = FILM_RENDER[task.renderer]
    strip = Image.new("RGB", (width, (FILM_BAND + height) * len(morphologies)), "white")
    draw = ImageDraw.Draw(strip)
    for row, (m, label) in enumerate(zip(morphologies, labels, strict=True)):
        seed = episode_seed(plan, generation, m)
        clip = rollout_frames(plan, weights, [m], [seed], steps, size=size, labelled=False)
        picks = np.linspace(0, len(clip.frames) - 1, frames).round().astype(int)
        boxes = [clip.boxes[i] for i in picks] if clip.boxes else [None] * frames
        scale = _film_scale([b for b in boxes if b is not None], size)
        top = row * (FILM_BAND + height)
        _write_fitted(draw, (4, top + 2, width - 4, top + FILM_BAND - 2), label)
        for n, i in enumerate(picks):
            strip.paste(_framed(Image.fromarray(clip.frames[i]), boxes[n], scale), (n * FILM_FRAME[0], top + FILM_BAND))
            area = (n * FILM_FRAME[0] + 3, top + FILM_BAND + 2, (n + 1) * FILM_FRAME[0] - 3, top + FILM_BAND + 14)
            _write_fitted(draw, area, f"step {i + 1}", box=True)
    buf = io.BytesIO()
    strip.save(buf, format="PNG")
    write_atomic(Path(out), buf.getvalue())
    return Path(out)


def film_label(task: tasks.Task, morphology: np.ndarray) -> str:
    """A body in a filmstrip's words: its space's parameters, names shortened (``ABBREVIATIONS``),
    values to 3 significant digits: ``"thigh_r 0.337, shin_r 0.528"``."""
    parts = []
    for name, value in zip(task.param_names, np.asarray(morphology, dtype=float), strict=True):
        for long, short in ABBREVIATIONS:
            name = name.replace(long, short)
        parts.append(f"{name} {value:.3g}")
    return ", ".join(parts)


def _film_scale(boxes: list[tuple[float, float, float, float]], size: tuple[int, int]) -> float:
    """The height of the picture region a row's frames are cut from: the body's largest box over
    the row taking ``FILM_FILL`` of it, no more than the picture holds."""
    aspect = FILM_FRAME[0] / FILM_FRAME[1]
    largest = min(size[1], size[0] / aspect)
    if not boxes:
        return largest
    return min(max(max(b[3] - b[1], (b[2] - b[0]) / aspect) for b in boxes) / FILM_FILL, largest)


def _framed(picture: Any, box: tuple[float, float, float, float] | None, scale: float) -> Any:
    """``picture`` cut to a ``FILM_FRAME``-shaped region ``scale`` pixels high centred on ``box``
    (kept inside the picture), resized to ``FILM_FRAME``."""
    w, h = scale * FILM_FRAME[0] / FILM_FRAME[1], scale
    cx, cy = (picture.width / 2, picture.height / 2) if box is None else ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2)
    left = min(max(cx - w / 2, 0.0), picture.width - w)
    top = min(max(cy - h / 2, 0.0), picture.height - h)
    return picture.crop((round(left), round(top), round(left + w), round(top + h))).resize(FILM_FRAME)


def _write_fitted(draw: Any, area: tuple[int, int, int, int], text: str, box: bool = False) -> None:
    """``text`` in ``area`` (left, top, right, bottom), in the largest size of the default font up
    to the area's height that fits its width (a white box behind it with ``box``)."""
    from PIL import ImageFont

    left, top, right, bottom = area
    for size in range(bottom - top, 5, -1):
        font = ImageFont.load_default(size=size)
        x0, y0, x1, y1 = draw.textbbox((left, top), text, font=font)
        if x1 <= right and y1 <= bottom:
            break
    if box:
        draw.rectangle((x0 - 2, y0 - 1, x1 + 2, y1 + 1), fill=(255, 255, 255))
    draw.text((left, top), text, fill=(0, 0, 0), font=font)
