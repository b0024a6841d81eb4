"""The reproduction pipeline end to end at a tiny size, and its resumption."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_chopsticks.cli import main
from lerobot_chopsticks.reproduce.pipeline import SCALES
from lerobot_chopsticks.reproduce.report import OBJECTS
from lerobot_chopsticks.reproduce.rows import ROWS, TABLE_I
from lerobot_chopsticks.seeds import training_seeds

SEEDS = training_seeds(SCALES["tiny"].seeds)  # 1000, 1001


def records(stage: str, agents, seeds=SEEDS) -> list[str]:
    """The stage records of ``stage`` for ``agents`` on every object and seed."""
    return [f"{stage}__{a}__{o}__{s}.json" for a in agents for o in OBJECTS for s in seeds]


def run_tiny(out, *flags):
    return main(
        ["reproduce", "--scale=tiny", f"--output_dir={out}", "--workers=1", "--skip_noise_gym=true", *flags]
    )


def rerun_records(out, *flags) -> list[str]:
    """Run the tiny pipeline on ``out`` again (with ``flags``); the stage records it wrote."""

    def stamps():
        return {p.name: p.stat().st_mtime_ns for p in (out / "stages").glob("*.json")}

    before = stamps()
    assert run_tiny(out, *flags) == 0
    after = stamps()
    return sorted(name for name in after if after[name] != before.get(name))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    assert run_tiny(out) == 0
    return out


@pytest.mark.slow
def test_tiny_run_writes_table_1_with_every_row_and_object(tiny_run):
    rows = json.loads((tiny_run / "table_1.json").read_text())["table_1"]
    assert [r["agent"] for r in rows] == [row.key for row in TABLE_I]
    for row in rows:
        assert set(row["mean"]) == {*OBJECTS, "all"}
        assert all(0.0 <= v <= 100.0 for v in row["mean"].values())
        agents = 1 if ROWS[row["agent"]].single_agent else len(SEEDS)
        assert len(row["per_agent"]["cube"]) == agents and row["trials_per_agent"]["cube"] == 2
    markdown = (tiny_run / "table_1.md").read_text()
    assert all(f"| {row.label} |" in markdown for row in TABLE_I) and "noise helps BC" in markdown
    for figure in ("heatmaps.png", "covariate_shift.png"):
        assert (tiny_run / figure).stat().st_size > 10_000
    shift = json.loads((tiny_run / "covariate_shift.json").read_text())
    assert set(shift) == {row.key for row in TABLE_I} and all(set(v) == set(OBJECTS) for v in shift.values())


@pytest.mark.slow
def test_a_resumed_run_skips_finished_stages(tiny_run):
    found = sorted(p.name for p in (tiny_run / "stages").glob("*.json"))
    single = [row.key for row in TABLE_I if row.single_agent]
    seeded = [row.key for row in TABLE_I if not row.single_agent]
    expected = [f"collect__{o}.json" for o in OBJECTS] + ["report.json"]
    expected += records("train", [a for a in seeded if a not in ("expert", "replay")])
    expected += records("train", ["knn_robotc", "knn_objc"], SEEDS[:1])  # nothing random: one agent
    expected += records("eval", seeded) + records("eval", single, SEEDS[:1])
    assert found == sorted(expected)
    # Lose one evaluation (as if the run had died there) and the report after it.
    (tiny_run / "stages" / "eval__bc_objc__ball14__1001.json").unlink()
    (tiny_run / "stages" / "report.json").unlink()
    rerun = rerun_records(tiny_run)
    assert rerun == ["eval__bc_objc__ball14__1001.json", "report.json"]


@pytest.mark.slow
def test_the_ensemble_is_its_two_agents_and_lerobot_eval_runs_it(tiny_run, tmp_path):
    """The Ensemble row is assembled from bc_objc_noise's network and knn_objc's index, into a
    checkpoint like lerobot-train's, which lerobot-eval loads."""
    import torch
    from safetensors.torch import load_file

    from lerobot_chopsticks.reproduce.pipeline import pretrained_path

    for obj in OBJECTS:
        path = pretrained_path(tiny_run, "ensemble", obj)
        ensemble = load_file(path / "model.safetensors")
        bc = load_file(pretrained_path(tiny_run, "bc_objc_noise", obj) / "model.safetensors")
        knn = load_file(pretrained_path(tiny_run, "knn_objc", obj) / "model.safetensors")
        knn.pop("train_anchor")
        assert ensemble.keys() == bc.keys() | knn.keys() | {"calibrated_alpha"}
        for key, value in (bc | knn).items():
            assert torch.equal(ensemble[key], value), (obj, key)
        alpha = json.loads((tiny_run / "stages" / f"train__ensemble__{obj}__1000.json").read_text())["alpha"]
        assert math.isfinite(alpha) and ensemble["calibrated_alpha"].item() == alpha
        bc_path = pretrained_path(tiny_run, "bc_objc_noise", obj)
        for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
            assert (path / name).read_text() == (bc_path / name).read_text()
        assert json.loads((path / "config.json").read_text())["type"] == "bc_knn_ensemble"
    eval_args = [
        f"--policy.path={pretrained_path(tiny_run, 'ensemble', 'cube')}",
        "--env.type=chopsticks",
        "--env.episode_length=15",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        f"--output_dir={tmp_path}",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run(
        [str(Path(sys.executable).with_name("lerobot-eval")), *eval_args],
        capture_output=True,
        text=True,
        env=env,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    assert json.loads((tmp_path / "eval_info.json").read_text())["overall"]["n_episodes"] == 1


@pytest.mark.slow
def test_rows_added_to_a_finished_run_are_trained_evaluated_and_reported_beside(tiny_run):
    """LeRobot's ACT, DART and DAgger (Diffusion Policy goes the way ACT does: its steps are
    test_extra_agents_are_lerobot_policies_..., its training and evaluation test_policy_lerobot_train's)."""
    import matplotlib.pyplot as plt
    from lerobot.datasets import LeRobotDataset

    rerun = rerun_records(tiny_run, "--extra_agents=[act,dart,dagger]")
    rows = ("act", "bc_objc_dart", "ensemble_dart", "bc_objc_dagger", "ensemble_dagger")
    new = records("eval", rows) + records("train", rows) + [f"collect_dart__{o}.json" for o in OBJECTS]
    new += [f"dagger__{o}__1__{s}.json" for o in OBJECTS for s in SEEDS]
    assert rerun == sorted([*new, "report.json"])
    # ACT: its config, for the scale's chunk steps, with the agent's seed.
    train = json.loads((tiny_run / "stages" / "train__act__cube__1001.json").read_text())["command"]
    assert "act.json" in train and "--steps=2" in train and "--seed=1001" in train
    # DART: BC+ObjC's config on DART demonstrations (their source says so).
    train = json.loads((tiny_run / "stages" / "train__bc_objc_dart__cube__1000.json").read_text())["command"]
    assert "bc_objc.json" in train and f"--dataset.root={tiny_run / 'data_dart' / 'cube'}" in train
    dart = LeRobotDataset("local/chopsticks_cube", root=tiny_run / "data_dart" / "cube")
    assert dart.meta.total_episodes == 2
    # DAgger, one round at this size: the demonstrations plus the round-0 agent's labelled rollout.
    demos = json.loads((tiny_run / "data" / "cube" / "meta" / "info.json").read_text())["total_frames"]
    record = json.loads((tiny_run / "stages" / "dagger__cube__1__1000.json").read_text())
    assert record["episodes"] == 1 and record["labels"] == demos + record["new_labels"] > demos
    # Each training seed has its own chain: seed 1001's round 1 rolls out its own round-0 agent.
    train = json.loads((tiny_run / "stages" / "train__bc_objc_dagger__cube__1001.json").read_text())[
        "command"
    ]
    assert (
        "bc_objc.json" in train and str(tiny_run / "data_dagger" / "cube" / "seed_1001" / "round_1") in train
    )
    beside = json.loads((tiny_run / "table_1.json").read_text())["beside_table_1"]
    assert [r["agent"] for r in beside] == list(rows)
    labels = {r["agent"]: r["labels"]["cube"] for r in beside}
    chains = [json.loads((tiny_run / "stages" / f"dagger__cube__1__{s}.json").read_text()) for s in SEEDS]
    assert (
        labels["bc_objc_dagger"] == labels["ensemble_dagger"] == round(sum(c["labels"] for c in chains) / 2)
    )
    assert labels["bc_objc_dart"] == labels["ensemble_dart"] == dart.meta.total_frames
    assert labels["act"] == demos
    markdown = (tiny_run / "table_1.md").read_text()
    assert "| BC+ObjC+DAgger |" in markdown and "| ACT |" in markdown
    assert set(json.loads((tiny_run / "covariate_shift.json").read_text())) >= set(rows)
    # A row of maps per row beside Table I, 2 inches each at 110 dpi.
    assert plt.imread(tiny_run / "heatmaps.png").shape[0] == 110 * 2 * (len(TABLE_I) + len(rows))
    # Left out again, the report is of Table I's rows alone.
    assert run_tiny(tiny_run) == 0
    assert json.loads((tiny_run / "table_1.json").read_text())["beside_table_1"] == []


@pytest.mark.slow
def test_the_stall_row_is_the_tables_bc_and_knn_with_the_stall_switch(tiny_run):
    """``--extra_agents=[stall]`` assembles, per seed, Table I's BC+ObjC+Noise agent and k-NN+ObjC
    with the stall switch (nothing trained again) and reports the row beside Table I."""
    import torch

    from lerobot_chopsticks.policies.bc_knn_ensemble.modeling_bc_knn_ensemble import BCKnnEnsemblePolicy
    from lerobot_chopsticks.reproduce.pipeline import pretrained_path

    rerun = rerun_records(tiny_run, "--extra_agents=[stall]")
    assert rerun == sorted(
        [*records("eval", ["ensemble_stall"]), *records("train", ["ensemble_stall"]), "report.json"]
    )
    stall = BCKnnEnsemblePolicy.from_pretrained(pretrained_path(tiny_run, "ensemble_stall", "cube", 1001))
    paper = BCKnnEnsemblePolicy.from_pretrained(pretrained_path(tiny_run, "ensemble", "cube", 1001))
    assert (stall.config.switch, paper.config.switch) == ("stall", "distance")
    for a, b in zip(stall.state_dict().values(), paper.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    beside = json.loads((tiny_run / "table_1.json").read_text())["beside_table_1"]
    assert [r["agent"] for r in beside] == ["ensemble_stall"]


def test_extra_agents_are_lerobot_policies_trained_for_their_configs_steps_at_full_scale(tmp_path, capsys):
    from lerobot_chopsticks.cli import parse_config
    from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR, SCALES, ReproduceConfig, train_args

    cfg = parse_config(ReproduceConfig, ["--extra_agents=[act,diffusion]"], "reproduce")
    assert cfg.extra_agents == ["act", "diffusion"]
    assert parse_config(ReproduceConfig, [], "reproduce").extra_agents == []
    full = train_args(tmp_path, "act", "cube", SCALES["full"], CONFIGS_DIR)
    assert (
        not any(a.startswith("--steps") for a in full) and f"--config_path={CONFIGS_DIR / 'act.json'}" in full
    )
    assert "--steps=200" in train_args(tmp_path, "diffusion", "cube", SCALES["quick"], CONFIGS_DIR)
    assert "--steps=10000" in train_args(tmp_path, "bc_objc", "cube", SCALES["full"], CONFIGS_DIR)
    with pytest.raises(SystemExit):
        parse_config(ReproduceConfig, ["--extra_agents=[act,pi0]"], "reproduce")
    assert (
        "extra_agents must be among act, diffusion, dart, dagger, stall; got pi0" in capsys.readouterr().err
    )


def test_scale_defaults_to_the_papers(capsys):
    from lerobot_chopsticks.cli import parse_config
    from lerobot_chopsticks.reproduce.pipeline import SCALES, ReproduceConfig

    assert parse_config(ReproduceConfig, [], "reproduce").scale == "full"
    assert parse_config(ReproduceConfig, ["--scale=quick"], "reproduce").scale == "quick"
    full, quick = SCALES["full"], SCALES["quick"]
    assert (full.demos, full.trials, full.single_trials, full.seeds) == (500, 25, 100, 5)
    assert quick.seeds >= 2  # a quick Table I with intervals over seeds
    with pytest.raises(SystemExit):
        parse_config(ReproduceConfig, ["--scale=huge"], "reproduce")
    assert "scale must be one of full, quick, tiny; got 'huge'" in capsys.readouterr().err
    assert parse_config(ReproduceConfig, ["--seeds=3"], "reproduce").seeds == 3
    for flag, message in (
        ("--seeds=0", "seeds must be at least 1; got 0"),
        ("--trainer=x", "trainer must be one of"),
    ):
        with pytest.raises(SystemExit):
            parse_config(ReproduceConfig, [flag], "reproduce")
        assert message in capsys.readouterr().err


def test_job_records_count_run_time_not_queue_time(tmp_path):
    import time
    from concurrent.futures import ThreadPoolExecutor

    from lerobot_chopsticks.reproduce.jobs import Job, Stages, run_jobs

    stages = Stages(tmp_path)
    # One worker (a thread: run_jobs takes any executor) runs them one after another.
    jobs = [Job(f"job:{i}", time.sleep, (0.3,)) for i in range(3)]
    with ThreadPoolExecutor(1) as pool:
        run_jobs(pool, stages, jobs, "test")
    seconds = [json.loads(stages.record(job.name).read_text())["seconds"] for job in jobs]
    assert all(0.25 <= s <= 0.5 for s in seconds), seconds  # the last one queued ~0.6 s


def test_unfinished_jobs_start_from_cleared_outputs_and_finished_ones_are_skipped(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    from lerobot_chopsticks.reproduce.jobs import Job, Stages, run_jobs

    stages = Stages(tmp_path)
    stages.finish("job:done", 1.0)
    leftovers = {name: tmp_path / name for name in ("done", "todo")}
    for path in leftovers.values():
        path.mkdir()
    jobs = [Job(f"job:{name}", dict, (), (path,)) for name, path in leftovers.items()]
    with ThreadPoolExecutor(1) as pool:
        run_jobs(pool, stages, jobs, "test")
    assert leftovers["done"].is_dir() and not leftovers["todo"].exists()
    assert json.loads(stages.record("job:done").read_text())["seconds"] == 1.0
    assert stages.done("job:todo")


def test_a_stage_done_from_other_inputs_runs_again(tmp_path):
    from lerobot_chopsticks.reproduce.jobs import Stages

    stages, calls = Stages(tmp_path), []
    assert stages.run("report", lambda: calls.append(1), inputs={"rows": ["a"]})
    assert not stages.run("report", lambda: calls.append(2), inputs={"rows": ["a"]})
    assert stages.run("report", lambda: calls.append(3), inputs={"rows": ["a", "b"]})
    assert calls == [1, 3] and json.loads(stages.record("report").read_text())["inputs"] == {
        "rows": ["a", "b"]
    }
    assert stages.run("collect", dict) and not stages.run("collect", dict)  # no inputs: done once


def test_a_job_waits_for_the_stages_it_comes_after(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    from lerobot_chopsticks.reproduce.jobs import Job, Stages, run_jobs

    stages = Stages(tmp_path)
    # Listed first, but os.mkdir of a/b fails unless job "a" has made a/ already.
    jobs = [Job("b", os.mkdir, (tmp_path / "a" / "b",), after=("a",)), Job("a", os.mkdir, (tmp_path / "a",))]
    with ThreadPoolExecutor(1) as pool:
        run_jobs(pool, stages, jobs, "test")
        assert (tmp_path / "a" / "b").is_dir() and stages.done("a") and stages.done("b")
        with pytest.raises(RuntimeError, match=r"jobs wait on stages that never finish: \['c'\]"):
            run_jobs(pool, stages, [Job("c", dict, after=("never",))], "test")


@pytest.mark.slow
def test_the_jobs_on_ray_give_the_local_pools_agents_and_evaluations(tiny_run, tmp_path, ray_alone):
    """A tiny run of one seed as Ray tasks (a local Ray instance of two CPUs) against the module's
    run on the local pool: the same checkpoints and the same trials, seed 1000's."""
    from lerobot_chopsticks.reproduce.pipeline import eval_record, pretrained_path

    out = tmp_path / "ray"
    assert run_tiny(out, "--jobs=ray", "--seeds=1") == 0
    for row in (r.key for r in TABLE_I):
        for obj in OBJECTS:
            ours, theirs = (json.loads(eval_record(run, row, obj).read_text()) for run in (out, tiny_run))
            assert ours == theirs, (row, obj)
            if row not in ("expert", "replay"):
                weights = [
                    (pretrained_path(run, row, obj) / "model.safetensors").read_bytes()
                    for run in (out, tiny_run)
                ]
                assert weights[0] == weights[1], (row, obj)
