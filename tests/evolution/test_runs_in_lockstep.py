"""Runs trained in lock-step are the runs trained alone: the same files, whatever shares the batch."""

import pytest
from helpers import snapshot, tiny_run

import morphgen
from morphgen import config as cfgmod
from morphgen.errors import SimulationError, Stopped
from morphgen.evolution import lockstep, training
from morphgen.rollout import backends

WALL = "wall_s"


def _files(run):
    """A run's files as bytes, generations.csv without its wall-time column (the only part that may differ)."""
    out = snapshot(run)
    lines = out.pop(next(k for k in out if k.name == "generations.csv")).decode().splitlines()
    col = lines[0].split(",").index(WALL)
    out["generations.csv"] = [",".join(v for j, v in enumerate(line.split(",")) if j != col) for line in lines]
    return out


def _together(tmp_path, datas, names, engine_name="serial"):
    prepared = [training.prepare_new(cfgmod.plan(d), tmp_path / n) for d, n in zip(datas, names, strict=True)]
    engine = backends.start(engine_name, 2 if engine_name == "processes" else 1)
    try:
        summaries = lockstep.train_together(prepared, engine)
    finally:
        engine.close()
    return summaries


def _run(**extra):
    """``tiny_run`` varying one parameter: 6 validation bodies a generation instead of the paper's 36."""
    space = {"thigh": {}} if extra.get("task") == "walker2d" else {"leg_width": {}}
    return tiny_run(**{"space": space, **extra})


OTHERS = [
    _run(seed=7, schedule="bandit"),
    _run(seed=4, schedule="uniform", generations=3),
    _run(seed=3, schedule="incremental", optimizer={"popsize": 6}),
    _run(seed=9, rollout={"backend": "serial", "max_steps": 20}),
    _run(task="walker2d", seed=1, rollout={"backend": "serial", "max_steps": 15}),
]


@pytest.mark.parametrize(
    "others", [0, pytest.param(5, marks=pytest.mark.slow)], ids=["alone-in-the-batch", "with-5-others"]
)
def test_a_run_in_lock_step_writes_the_files_it_writes_alone(tmp_path, others):
    mine = _run(schedule="random", seed=5)
    morphgen.train(mine, out=tmp_path / "alone", progress=False)
    datas = [mine, *OTHERS[:others]]
    names = ["mine", *[f"other-{i}" for i in range(others)]]
    summaries = _together(tmp_path, datas, names, "processes")
    assert _files(tmp_path / "mine") == _files(tmp_path / "alone")
    assert [s.generations for s in summaries] == [d["generations"] for d in datas]
    if others:  # the last, of another task (a batch of its own each generation), is its own alone too
        morphgen.train(datas[-1], out=tmp_path / "last-alone", progress=False)
        assert _files(tmp_path / names[-1]) == _files(tmp_path / "last-alone")


@pytest.mark.slow
def test_lock_step_runs_resumed_from_their_checkpoints_equal_straight_runs(tmp_path):
    datas = [_run(seed=5, generations=2), _run(seed=6, schedule="bandit", generations=2)]
    _together(tmp_path, datas, ["a", "b"])
    prepared = [training.prepare_resume(tmp_path / n, generations=4) for n in ("a", "b")]
    engine = backends.start("serial")
    lockstep.train_together(prepared, engine)
    for data, name in zip(datas, ["a", "b"], strict=True):
        morphgen.train({**data, "generations": 4}, out=tmp_path / f"{name}-straight", progress=False)
        assert _files(tmp_path / name) == _files(tmp_path / f"{name}-straight")


def test_a_failing_run_stops_the_others_resumable_and_its_error_is_raised(tmp_path, monkeypatch):
    from morphgen.evolution import trainer

    real = trainer.Trainer.step

    def step(self):
        if self.cfg.seed == 6 and self.generation == 3:
            raise SimulationError("generation 3: diverged (injected)")
        return real(self)

    monkeypatch.setattr(trainer.Trainer, "step", step)
    datas = [_run(seed=5), _run(seed=6)]
    with pytest.raises(SimulationError, match="injected"):
        _together(tmp_path, datas, ["a", "b"])
    monkeypatch.setattr(trainer.Trainer, "step", real)
    morphgen.train(resume=tmp_path / "a", progress=False)
    morphgen.train(datas[0], out=tmp_path / "a-straight", progress=False)
    assert _files(tmp_path / "a") == _files(tmp_path / "a-straight")


@pytest.mark.slow
def test_a_stop_while_the_engine_runs_leaves_every_run_resumable(tmp_path, monkeypatch):
    engine = backends.start("serial")
    real, calls = engine.run, []

    def run(batch):
        calls.append(len(batch))
        if len(calls) == 5:  # generation 2's population: checkpoints at 2 were made
            raise Stopped("stopped", 2)
        return real(batch)

    monkeypatch.setattr(engine, "run", run)
    datas = [_run(seed=5), _run(seed=6, schedule="bandit")]
    prepared = [training.prepare_new(cfgmod.plan(d), tmp_path / n) for d, n in zip(datas, "ab", strict=True)]
    with pytest.raises(Stopped):
        lockstep.train_together(prepared, engine)
    assert calls[:4] == [8, 12, 8, 12]  # each generation: both populations in one batch, then both validations
    for data, name in zip(datas, "ab", strict=True):
        morphgen.train(resume=tmp_path / name, progress=False)
        morphgen.train(data, out=tmp_path / f"{name}-straight", progress=False)
        assert _files(tmp_path / name) == _files(tmp_path / f"{name}-straight")
