"""Extension: user schedules, tasks and backends from outside the package; contracts over every registered name."""

import dataclasses
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest
from helpers import straight_and_resumed, tiny_run

import morphgen
from morphgen import schedules, tasks
from morphgen.errors import ConfigError, PluginError
from morphgen.optimizer import ALGORITHMS
from morphgen.rollout import backends
from morphgen.schedules.state import FieldState
from morphgen.testing import check_backend, check_schedule, check_task

USER_MODULE = '''
import dataclasses
from dataclasses import dataclass, field

import numpy as np

from morphgen import schedules, tasks
from morphgen.rollout.backends.serial import SerialBackend
from morphgen.schedules.state import FieldState

TASK = dataclasses.replace(tasks.get("bipedal"), name="narrow-bipedal")
TASK = TASK.with_train_box({"leg_width": (9, 11), "leg_height": (30, 34)})


@dataclass
class Corners(FieldState):
    """Cycle through the four corners of the training box."""
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    visits: int = field(init=False, default=0)

    def propose(self, generation, rng):
        corner = [(0, 0), (1, 0), (0, 1), (1, 1)][generation % 4]
        return np.where(np.array(corner) == 0, self.low, self.high)

    def observe(self, generation, morphology, f, pop_best=None):
        self.visits += 1

    def record(self):
        return {"visits": self.visits}


class CountingBackend(SerialBackend):
    batches = 0

    def run(self, batch):
        CountingBackend.batches += 1
        return super().run(batch)
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_morphgen_plugins.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    yield tmp_path
    for reg in (schedules.REGISTRY, tasks.REGISTRY, backends.REGISTRY):
        for name in list(reg.user_entries()):
            if name not in ("egreedy", "alp-gmm"):
                reg._entries.pop(name)
                reg._loaded.pop(name, None)


def small(**extra):
    return tiny_run(**{"seed": 1, **extra})


@pytest.mark.slow
def test_user_schedule_task_and_backend_work_beside_the_builtins(user_module, tmp_path):
    schedules.register("corners", "my_morphgen_plugins:Corners")
    tasks.register("narrow-bipedal", "my_morphgen_plugins:TASK")
    backends.register("counting", "my_morphgen_plugins:CountingBackend")
    assert {"random", "bandit", "beta", "corners"} <= set(schedules.names())
    assert {"bipedal", "walker2d", "ant", "narrow-bipedal"} <= set(tasks.names())
    assert {"serial", "processes", "ray", "counting"} <= set(backends.names())
    run = tmp_path / "run"
    morphgen.train(
        small(task="narrow-bipedal", schedule={"name": "corners"}, rollout={"backend": "counting", "max_steps": 30}),
        out=run,
        progress=False,
    )
    frame = morphgen.load_run(run).generations
    assert frame["m_leg_width"].tolist() == [9, 11, 9, 11] and frame["visits"].tolist() == [1, 2, 3, 4]
    assert backends.REGISTRY.load("counting").batches == 8  # population + validation per generation
    # The user's task on the processes backend: its entry point travels to the workers.
    morphgen.train(
        small(task="narrow-bipedal", rollout={"backend": "processes", "workers": 2, "max_steps": 30}),
        out=tmp_path / "procs",
        progress=False,
    )
    serial = small(task="narrow-bipedal")
    morphgen.train(serial, out=tmp_path / "serial", progress=False)
    a = pd.read_csv(tmp_path / "procs/generations.csv").drop(columns="wall_s")
    b = pd.read_csv(tmp_path / "serial/generations.csv").drop(columns="wall_s")
    pd.testing.assert_frame_equal(a, b, check_exact=True)


MARKING = """
import os
from dataclasses import dataclass

import numpy as np

from morphgen.schedules.state import FieldState


@dataclass
class Marking(FieldState):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray

    def __post_init__(self):
        with open(os.environ["MORPHGEN_TEST_MARK"], "a") as f:
            f.write(f"{os.getpid()}\\n")

    def propose(self, generation, rng):
        return self.low

    def observe(self, generation, morphology, f, pop_best=None):
        pass

    def record(self):
        return {}
"""


@pytest.mark.slow
def test_a_run_process_takes_the_experiment_s_environment_and_path_as_they_are_when_its_run_is_handed_out(
    user_module, tmp_path, monkeypatch
):
    from morphgen import experiment

    spec = {"name": "x", "tasks": ["bipedal"], "seeds": [0], "scoring": {"episodes": 1}}
    spec["run"] = {"generations": 2, "optimizer": {"popsize": 4}, "rollout": {"max_steps": 10}}
    experiment.run_experiment(
        experiment.spec_from_dict({**spec, "variants": ["random"]}), tmp_path / "a", jobs=2, progress=False
    )
    later = tmp_path / "later"  # on the path and in the environment only once run processes exist
    later.mkdir()
    (later / "marking.py").write_text(MARKING)
    monkeypatch.syspath_prepend(str(later))
    monkeypatch.setenv("MORPHGEN_TEST_MARK", str(tmp_path / "marks"))
    schedules.register("marking", "marking:Marking")
    exp = experiment.spec_from_dict({**spec, "variants": {"m": {"schedule": "marking"}}})
    experiment.run_experiment(exp, tmp_path / "b", jobs=2, progress=False)
    pids = set((tmp_path / "marks").read_text().split())
    assert pids - {str(os.getpid())}, "no run process made the schedule under the experiment's environment"


def test_registering_first_keeps_the_builtins_and_clashes_and_typos_are_clear(user_module):
    code = textwrap.dedent(
        """
        from morphgen import schedules
        schedules.register("corners", "my_morphgen_plugins:Corners")
        print(",".join(schedules.names()))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().split(",")[:7] == ["random", "incremental", "uniform", "gaussian", "cauchy", "beta", "bandit"]
    assert out.strip().endswith("corners")
    with pytest.raises(ConfigError, match="schedule 'bandit' is already registered"):
        schedules.register("bandit", "my_morphgen_plugins:Corners")
    with pytest.raises(ConfigError, match="did you mean 'bandit'"):
        schedules.canonical("bandt")
    with pytest.raises(ConfigError, match="did you mean 'walker2d'"):
        tasks.get("walker2")
    with pytest.raises(ConfigError, match="rollout.backend: .*did you mean 'processes'"):
        backends.check("process", None)


def test_installed_plugins_are_found_through_entry_points(user_module):
    dist = user_module / "my_morphgen_plugins-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-morphgen-plugins\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[morphgen.schedules]\ncorners = my_morphgen_plugins:Corners\n")
    code = (
        "from morphgen import schedules; import numpy as np; "
        "print(schedules.make('corners', np.zeros(2), np.ones(2), np.zeros((36, 2))).propose(1, None))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[1. 0.]"


@pytest.mark.parametrize("name", schedules.names())
def test_every_schedule_keeps_the_protocol_and_continues_identically_from_its_state(name):
    check_schedule(name, **({"fit_rate": 10} if name == "alp-gmm" else {}))


@pytest.mark.parametrize("name", schedules.names())
def test_every_schedule_works_in_a_three_parameter_space_or_refuses_it_when_configured(name):
    from morphgen import config as cfgmod

    space = {"leg_width_1": {}, "leg_width_2": {}, "terrain_roughness": {}}
    settings = {"fit_rate": 10} if name == "alp-gmm" else {}
    try:
        cfgmod.plan({"task": "bipedal", "space": space, "schedule": {"name": name, **settings}})
    except ConfigError as exc:
        assert name in ("border-incremental",), f"{name} refuses three parameters: {exc}"
        assert "this space has 3" in str(exc)
        return
    check_schedule(name, space=space, **settings)


@pytest.mark.parametrize(
    "name", [name if name == "xnes" else pytest.param(name, marks=pytest.mark.slow) for name in ALGORITHMS]
)
def test_every_optimizer_resumes_equal_to_a_straight_run(tmp_path, name):
    data = small(task="bipedal", optimizer={"name": name, "popsize": 6})
    a, b = straight_and_resumed(tmp_path, data, 2)
    pd.testing.assert_frame_equal(a, b, check_exact=True)


@pytest.mark.slow
@pytest.mark.ray
@pytest.mark.parametrize("name", backends.names())
def test_every_backend_returns_what_serial_returns(name):
    check_backend(name)


def test_egreedy_explores_an_epsilon_share_and_learns_the_paying_arm():
    task = tasks.get("bipedal")
    s = schedules.make("egreedy", task.train_low, task.train_high, task.validation_set(), epsilon=0.2)
    picks, explored = [], 0
    for g in range(3000):
        s.propose(g, np.random.default_rng([9, g]))
        explored += s.explored
        f = -float(g) if s.arm == 7 else 1e6  # only arm 7 ever improves f
        s.observe(g, task.validation_set()[s.arm], f)
        picks.append(s.arm)
    assert explored / 3000 == pytest.approx(0.2, abs=0.03)
    assert np.mean(np.array(picks[-1000:]) == 7) == pytest.approx(0.8 + 0.2 / 36, abs=0.04)


def test_alp_gmm_concentrates_where_scores_change():
    task = tasks.get("bipedal")
    low, high = task.train_low, task.train_high
    s = schedules.make("alp-gmm", low, high, task.validation_set(), fit_rate=40)
    noise = np.random.default_rng(1)
    corner = []
    for g in range(400):
        m = s.propose(g, np.random.default_rng([3, g]))
        in_corner = bool(np.all(m > (low + high) / 2))
        score = float(noise.normal(0, 50)) if in_corner else 0.0  # learning progress only in one quadrant
        s.observe(g, m, 0.0, score)
        corner.append(in_corner)
    assert s.record()["components"] >= 2
    assert np.mean(corner[:40]) < 0.45  # uniform while bootstrapping
    assert np.mean(corner[-120:]) > 0.5, "ALP-GMM must sample mostly where the scores change"


@pytest.mark.slow
def test_evolution_learns(tmp_path):
    """The one test that fails if evolution stops evolving: a short run clearly beats its first generation."""
    data = {
        "task": "bipedal",
        "seed": 0,
        "generations": 25,
        "optimizer": {"popsize": 10},
        "rollout": {"backend": "processes", "workers": 2, "max_steps": 120},
    }
    morphgen.train(data, out=tmp_path / "learn", progress=False)
    frame = morphgen.load_run(tmp_path / "learn").generations
    first, best = frame["f"].iloc[0], frame["best_f"].iloc[-1]
    assert best < first - 25 and best < 20, f"validation f went from {first:.1f} to {best:.1f} only"


def test_the_extending_walk_through_schedule_works_as_written(tmp_path, monkeypatch):
    from pathlib import Path

    doc = (Path(__file__).parent.parent / "docs" / "extending.md").read_text()
    module = doc.split("```python\n", 1)[1].split("```", 1)[0]
    (tmp_path / "my_schedules.py").write_text(module)
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        __import__("my_schedules")
        check_schedule("widening")  # as the walk-through checks it
        out = tmp_path / "run"
        morphgen.train(small(task="bipedal", schedule={"name": "widening", "warmup": 2}), out=out, progress=False)
        frame = morphgen.load_run(out).generations
        assert frame["widest"].tolist() == [0.5, 1.0, 1.0, 1.0]
        assert frame["m_leg_width"].between(7, 17).all()
    finally:
        schedules.REGISTRY._entries.pop("widening", None)
        schedules.REGISTRY._loaded.pop("widening", None)


@dataclass
class _Misbehaving(FieldState):
    """A plugin schedule that returns ``proposal`` and records ``columns``."""

    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    proposal: object = None
    columns: tuple = ()
    recorded: object = "columns"

    def propose(self, generation, rng):
        return self.low if self.proposal is None else self.proposal

    def observe(self, generation, morphology, f, pop_best=None):
        return None

    def record(self):
        return dict.fromkeys(self.columns, 1.0) if self.recorded == "columns" else self.recorded


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"columns": ("best_f", "mine")}, "record.. returns best_f, morphgen's own columns of generations.csv"),
        ({"proposal": [25.0, 34.0]}, r"proposed \[25.0, 34.0\] at generation 0, outside the training box"),
        ({"proposal": [float("nan"), 34.0]}, "a morphology is 2 finite numbers .leg_width, leg_height."),
        ({"proposal": [8.0, 30.0, 1.0]}, "a morphology is 2 finite numbers"),
        ({"proposal": "wide"}, "proposed 'wide' at generation 0"),
        ({"recorded": {"note": "a\nb"}}, r"record\(\) returned 'note': 'a\\nb' at generation 0; a column is"),
        ({"recorded": {"note": ""}}, r"record\(\) returned 'note': '' at generation 0"),
        ({"recorded": None}, r"record\(\) returned None at generation 0; it returns a dict"),
        ({"recorded": {"a,b": [1]}}, r"record\(\) returned 'a,b': \[1\]"),
    ],
)
def test_a_misbehaving_plugin_schedule_stops_the_run_at_once_naming_itself(tmp_path, settings, match):
    schedules.register("misbehaving", _Misbehaving)
    try:
        with pytest.raises(ConfigError, match=match) as caught:
            morphgen.train(small(schedule={"name": "misbehaving", **settings}), out=tmp_path / "run", progress=False)
        assert "schedule 'misbehaving'" in str(caught.value)
        assert not (tmp_path / "run").exists(), "a failed start leaves no directory"
    finally:
        schedules.REGISTRY._entries.pop("misbehaving")
        schedules.REGISTRY._loaded.pop("misbehaving", None)


def test_an_installed_entry_point_named_like_a_builtin_is_a_clear_error(user_module):
    dist = user_module / "my_morphgen_plugins-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-morphgen-plugins\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[morphgen.schedules]\nrandom = my_morphgen_plugins:Corners\n")
    code = "from morphgen import schedules; schedules.names()"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode != 0
    assert "entry point 'random' = 'my_morphgen_plugins:Corners' in group morphgen.schedules" in proc.stderr
    assert "(package my-morphgen-plugins)" in proc.stderr and "pick another name" in proc.stderr


@pytest.mark.parametrize(
    ("entry", "reason"),
    [
        ("no_such_plugin_module:TASK", "ModuleNotFoundError: No module named 'no_such_plugin_module'"),
        ("my_morphgen_plugins:NOT_THERE", "AttributeError"),
        ("my_broken_plugin:TASK", "RuntimeError: the plugin's own start-up failed"),
    ],
)
def test_a_plugin_that_cannot_be_loaded_is_one_line_naming_its_entry_point(user_module, capsys, entry, reason):
    from morphgen.cli import main as cli_main

    (user_module / "my_broken_plugin.py").write_text('raise RuntimeError("the plugin\'s own start-up failed")\n')
    tasks.register("broken", entry)
    code = cli_main(["train", "--task", "broken", "--out", str(user_module / "run"), "--generations", "1"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert f"task 'broken': its entry point '{entry}' cannot be loaded ({reason}" in err
    assert not (user_module / "run").exists()


def test_a_task_whose_obs_dim_is_not_its_environments_is_refused_naming_it(user_module):
    (user_module / "my_wrong_task.py").write_text(
        "import dataclasses\nfrom morphgen import tasks\n"
        "TASK = dataclasses.replace(tasks.get('bipedal'), name='wrong-bipedal', obs_dim=25)\n"
    )
    tasks.register("wrong-bipedal", "my_wrong_task:TASK")
    with pytest.raises(ConfigError, match=r"task 'wrong-bipedal' \(.*\) declares obs_dim 25 and act_dim 4, but its "):
        morphgen.train(small(task="wrong-bipedal"), out=user_module / "run", progress=False)


@dataclass
class _Forgetful(FieldState):
    """Keeps a counter in a field that ``state()`` does not see (a setting), so a restored copy drifts."""

    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    seen: int = 0

    def propose(self, generation, rng):
        return self.low + (self.high - self.low) * ((self.seen % 3) / 2)

    def observe(self, generation, morphology, f, pop_best=None):
        self.seen += 1

    def record(self):
        return {}


@dataclass
class _OldProtocol(_Forgetful):
    def observe(self, generation, morphology, f):  # written before observe took pop_best
        self.seen += 1


@pytest.mark.parametrize(
    ("cls", "match"),
    [
        (_Forgetful, "restored from its state\\(\\), it does not continue as the original"),
        (
            _OldProtocol,
            r"observe\(self, generation, morphology, f\) cannot be called as "
            r"observe\(generation, morphology, f, pop_best\)",
        ),
    ],
)
def test_the_schedule_checker_names_a_plugin_that_breaks_the_protocol(cls, match):
    schedules.register("broken-schedule", cls)
    try:
        with pytest.raises(PluginError, match=f"schedule 'broken-schedule' \\(.*_[A-Za-z]+\\): {match}"):
            check_schedule("broken-schedule")
        if cls is _OldProtocol:  # a run is refused at its start, naming the plugin, not deep inside it
            with pytest.raises(PluginError, match="broken-schedule"):
                morphgen.train(small(schedule={"name": "broken-schedule"}), out="/nonexistent/never", progress=False)
    finally:
        schedules.REGISTRY._entries.pop("broken-schedule")
        schedules.REGISTRY._loaded.pop("broken-schedule", None)


def test_the_task_checker_names_a_task_whose_spaces_are_not_its_environments(user_module):
    (user_module / "my_wrong_act_task.py").write_text(
        "import dataclasses\nfrom morphgen import tasks\n"
        "TASK = dataclasses.replace(tasks.get('bipedal'), name='wrong-act-bipedal', act_dim=5)\n"
    )
    tasks.register("wrong-act-bipedal", "my_wrong_act_task:TASK")
    with pytest.raises(
        PluginError, match=r"task 'wrong-act-bipedal' \(my_wrong_act_task:TASK\) declares obs_dim 24 and act_dim 5"
    ):
        check_task("wrong-act-bipedal")


class _OldBackend(backends.REGISTRY.load("serial")):
    def run(self, batch, generation):  # written to a protocol that passed the generation
        return super().run(batch)


class _NoAddressBackend:
    def __init__(self, workers):
        self.workers = workers


class _OldStepper:
    def __init__(self, envs):
        self.envs = envs

    def reset(self, seeds):  # before reset took the observations to fill
        pass

    def step(self, actions, obs):
        pass

    def swap(self, a, b):
        pass


_NOT_A_TASK = {"name": "old-plugin"}
_OLD_STEPPER_TASK = dataclasses.replace(tasks.get("bipedal"), name="old-plugin", lockstep=_OldStepper)


@pytest.mark.parametrize(
    ("kind", "plugin", "match"),
    [
        ("backend", _OldBackend, r"run\(self, batch, generation\) cannot be called as run\(batch\)"),
        ("backend", _NoAddressBackend, r"cls\(workers\) cannot be called as cls\(workers=N, address=A\)"),
        ("task", "test_extension:_OLD_STEPPER_TASK", r"reset\(self, seeds\) cannot be called as reset\(seeds, obs\)"),
        ("task", "morphgen.tasks.bipedal:TASK", r"is registered as 'old-plugin' but calls itself 'bipedal'"),
        ("task", "test_extension:_NOT_A_TASK", r"is a dict, not a morphgen.tasks.Task"),
    ],
)
def test_a_task_or_backend_written_to_another_protocol_is_refused_when_first_used_naming_it(kind, plugin, match):
    registry = {"backend": backends.REGISTRY, "task": tasks.REGISTRY}[kind]
    registry.register("old-plugin", plugin)
    settings = {"rollout": {"backend": "old-plugin"}} if kind == "backend" else {"task": "old-plugin"}
    try:
        with pytest.raises(PluginError, match=f"{kind} 'old-plugin' \\(.*\\)[: ].*{match}"):
            morphgen.train(small(**settings), out="/nonexistent/never", progress=False)
    finally:
        registry._entries.pop("old-plugin")
        registry._loaded.pop("old-plugin", None)


def test_a_task_plugin_whose_files_are_missing_is_a_plugin_error_naming_it(user_module, capsys):
    (user_module / "my_asset_task.py").write_text(
        "import dataclasses\nfrom morphgen import tasks\n"
        "def factory(morphology=None, **env):\n"
        "    open('/nonexistent/asset.xml')\n"
        "TASK = dataclasses.replace(tasks.get('bipedal'), name='asset-bipedal', env_factory=factory)\n"
    )
    tasks.register("asset-bipedal", "my_asset_task:TASK")
    with pytest.raises(PluginError, match=r"task 'asset-bipedal' \(my_asset_task:TASK\): its environment cannot be"):
        morphgen.train(small(task="asset-bipedal"), out=user_module / "run", progress=False)
