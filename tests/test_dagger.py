"""``lerobot-chopsticks dagger``: a tiny run end to end, its resumption, the expert's relabelling."""

import numpy as np
import pytest
import torch
from lerobot.datasets import LeRobotDataset

from lerobot_chopsticks.cli import main
from lerobot_chopsticks.data.trajectory import dagger_source
from lerobot_chopsticks.data.writer import read_episode_infos
from lerobot_chopsticks.reproduce.aggregate import relabelled, round_seed
from lerobot_chopsticks.reproduce.dagger import data_dir, repo_id
from lerobot_chopsticks.sim.expert import ScriptedExpert

LENGTH = 40  # steps per rollout: the barely trained agent never succeeds, so each runs to the end
TINY = ["--episodes_per_round=2", "--demos=1", "--steps=20", f"--episode_length={LENGTH}"]


def dagger(out, *flags: str) -> int:
    return main(["dagger", "--task=cube", f"--output_dir={out}", "--rounds=1", "--workers=1", *flags])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("dagger")
    assert dagger(out, *TINY) == 0
    return out


def shadow_labels(states: np.ndarray) -> np.ndarray:
    expert = ScriptedExpert("cube", seed=None)
    return np.array([expert.act(s) for s in states])


@pytest.mark.slow
def test_the_aggregate_holds_the_demos_and_the_rollouts_labelled_by_the_expert(tiny_run):
    demos = read_episode_infos(data_dir(tiny_run, 0))
    infos = read_episode_infos(data_dir(tiny_run, 1))
    assert infos[: len(demos)] == demos and [d.source for d in demos] == ["sim"]
    rollouts = infos[len(demos) :]
    assert [(i.source, i.seed, i.placement) for i in rollouts] == [
        (dagger_source(1), round_seed(1, e), "random") for e in range(2)
    ]
    frames = LeRobotDataset(repo_id("cube"), root=data_dir(tiny_run, 1)).hf_dataset.with_format("numpy")[:]
    for episode in range(len(demos), len(infos)):
        rows = frames["episode_index"] == episode
        states, actions = frames["observation.state"][rows], frames["action"][rows]
        assert len(states) == LENGTH
        # Up to float32 rounding: the writer renormalises the label's quaternion.
        np.testing.assert_allclose(actions, shadow_labels(states.astype(np.float64)), rtol=0, atol=1e-6)


@pytest.mark.slow
def test_a_rerun_skips_the_finished_rounds_and_prints_them(tiny_run, capsys):
    before = {p.name: p.stat().st_mtime_ns for p in (tiny_run / "stages").glob("*.json")}
    assert sorted(before) == ["demos.json", "rollout__1.json", "train__0.json", "train__1.json"]
    capsys.readouterr()
    assert dagger(tiny_run, *TINY) == 0
    after = {p.name: p.stat().st_mtime_ns for p in (tiny_run / "stages").glob("*.json")}
    assert after == before
    lines = capsys.readouterr().out.splitlines()
    demo_labels = LeRobotDataset(repo_id("cube"), root=data_dir(tiny_run, 0)).meta.total_frames
    assert f"round 0: {demo_labels} labels (demonstrations)" in lines
    assert (
        f"round 1: {demo_labels + 2 * LENGTH} labels (+{2 * LENGTH}), rollout success of agent 0: 0/2 (0 %)"
        in lines
    )


@pytest.mark.slow
def test_other_settings_in_the_same_directory_are_refused(tiny_run, capsys):
    assert dagger(tiny_run, *TINY, "--episode_length=50") == 2
    assert "episode_length 40 -> 50" in capsys.readouterr().err


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--rounds=0"], "rounds and steps must be at least 1"),
        (["--episodes_per_round=0"], "episodes_per_round must be between 1 and 10000"),
        (["--demos=nowhere"], "demos=nowhere: neither a count nor a LeRobotDataset"),
        (["--config=nowhere.json"], "config=nowhere.json: no such file"),
    ],
)
def test_bad_arguments_are_named(tmp_path, capsys, flags, message):
    assert dagger(tmp_path / "run", *TINY, *flags) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_relabelling_runs_the_expert_in_shadow_per_episode_and_drops_the_final_state():
    from lerobot_chopsticks.sim.env import ChopsticksEnv

    env, expert = ChopsticksEnv("cube", placement="random"), ScriptedExpert("cube", seed=None)
    episodes = []
    for seed in (3, 4):  # states of expert rollouts: the phase advances, so counters matter
        obs, _ = env.reset(seed=seed)
        expert.reset(None)
        states = [obs["agent_pos"]]
        for _ in range(300):
            obs, *_ = env.step(expert.act(states[-1]))
            states.append(obs["agent_pos"])
        episodes.append(np.array(states, dtype=np.float32))
    assert expert.phase != "approach"
    info = {
        "episodes": {
            "observation.state": torch.from_numpy(np.concatenate(episodes)),
            "episode_index": torch.tensor([i for i, e in enumerate(episodes) for _ in e]),
        },
        "per_episode": [{"episode_ix": i, "seed": 10 + i, "success": False} for i in range(2)],
    }
    trajectories = relabelled(info, "cube", 2, model_error_seed=0)
    for traj, states in zip(trajectories, episodes, strict=True):
        np.testing.assert_array_equal(traj.states, states[:-1])
        np.testing.assert_array_equal(traj.actions, shadow_labels(states[:-1].astype(np.float64)))
    assert [(t.info.seed, t.info.source, t.info.success) for t in trajectories] == [
        (10, "sim_dagger:round=2", False),
        (11, "sim_dagger:round=2", False),
    ]
