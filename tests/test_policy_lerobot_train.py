"""configs/ with lerobot-train, then lerobot-eval on the checkpoints in the chopsticks env.

The three trainings run in one subprocess and the three evaluations in another (each calls the
CLI's ``main()`` with its argv, as the console scripts do), to pay LeRobot's start-up once each.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from safetensors.torch import load_file

pytest.importorskip("accelerate", reason="lerobot-train needs accelerate (lerobot[training])")

import lerobot.policies  # noqa: F401  (registers LeRobot's own configs, act and diffusion, as lerobot-train does)
from lerobot.configs.train import TrainPipelineConfig
from policy_helpers import make_dataset

import lerobot_chopsticks  # noqa: F401  (registers the policy types)
from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted(CONFIGS_DIR.glob("*.json"))
TABLE_I = {"bc_robotc", "bc_objc", "bc_objc_noise", "knn_robotc", "knn_objc", "ensemble"}
LEROBOT_POLICIES = {"act", "diffusion"}  # LeRobot's own, on observation.state + environment_state
TRAINED = ("bc_objc_noise", "knn_objc", "ensemble")  # one of each policy type
BATCH = 64

DRIVER = """
import json, sys
from lerobot.scripts import lerobot_eval, lerobot_train
for script, argv in json.loads(sys.argv[1]):
    sys.argv = [script, *argv]
    (lerobot_train if script == "lerobot-train" else lerobot_eval).main()
"""


def run_clis(runs: list[tuple[str, list[str]]]) -> None:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run(
        [sys.executable, "-c", DRIVER, json.dumps(runs)], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr[-4000:]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("train") / "ds", n_episodes=5, length=40)


def dataset_args(dataset) -> list[str]:
    return [f"--dataset.repo_id={dataset.repo_id}", f"--dataset.root={dataset.root}"]


def test_there_is_one_config_per_table_i_agent_and_it_needs_only_the_dataset(dataset):
    assert {path.stem for path in CONFIGS} == TABLE_I | LEROBOT_POLICIES
    for path in CONFIGS:
        cfg = TrainPipelineConfig.from_pretrained(path, cli_args=dataset_args(dataset))
        cfg.validate()
        assert cfg.dataset.root == str(dataset.root) and not cfg.policy.push_to_hub
        assert cfg.num_workers == 0 and cfg.save_freq == 0 and not cfg.wandb.enable and cfg.env_eval_freq == 0


@pytest.fixture(scope="module")
def clis(dataset, tmp_path_factory):
    """LeRobot's CLIs on the policies, in one interpreter (a CLI's start-up is most of a run):
    one epoch (ceil(frames / batch) steps) of each of the paper's policy types from its Table I
    config, ACT and Diffusion Policy from configs/ on a dataset as collect/convert write it, and
    lerobot-eval of every checkpoint in the chopsticks env. The paths."""
    from lerobot_chopsticks.data.synthetic import synthetic_trajectory
    from lerobot_chopsticks.data.writer import write_dataset

    out = tmp_path_factory.mktemp("runs")
    steps = math.ceil(dataset.num_frames / BATCH)
    runs = [
        (
            "lerobot-train",
            [
                f"--config_path={CONFIGS_DIR / f'{name}.json'}",
                *dataset_args(dataset),
                f"--steps={steps}",
                f"--batch_size={BATCH}",
                f"--output_dir={out / name}",
            ],
        )
        for name in TRAINED
    ]
    written = out / "written"
    write_dataset([synthetic_trajectory(s, length=40) for s in range(3)], written, "test/ball14", "ball14")
    args = ["--dataset.repo_id=test/ball14", f"--dataset.root={written}", "--steps=2", "--batch_size=4"]
    runs += [
        (
            "lerobot-train",
            [f"--config_path={CONFIGS_DIR / f'{name}.json'}", *args, f"--output_dir={out / name}"],
        )
        for name in sorted(LEROBOT_POLICIES)
    ]
    checkpoints = {name: out / name / "checkpoints" / "last" / "pretrained_model" for name in TRAINED}
    chunking = {name: out / name / "checkpoints" / "last" / "pretrained_model" for name in LEROBOT_POLICIES}
    eval_args = ["--env.type=chopsticks", "--eval.batch_size=1"]
    runs += [
        (
            "lerobot-eval",
            [
                f"--policy.path={path}",
                *eval_args,
                "--env.episode_length=15",
                "--eval.n_episodes=2",
                f"--output_dir={out / f'eval_{name}'}",
            ],
        )
        for name, path in checkpoints.items()
    ]
    runs += [
        (
            "lerobot-eval",
            [
                f"--policy.path={path}",
                *eval_args,
                "--env.task=ball14",
                "--env.episode_length=10",
                "--eval.n_episodes=1",
                f"--output_dir={out / f'eval_{name}'}",
            ],
        )
        for name, path in sorted(chunking.items())
    ]
    run_clis(runs)
    return {"checkpoints": checkpoints, "chunking": chunking, "evals": out}


@pytest.fixture(scope="module")
def checkpoints(clis):
    return clis["checkpoints"]


@pytest.mark.slow
def test_lerobot_train_writes_checkpoints_with_the_whole_index(dataset, checkpoints):
    for name, path in checkpoints.items():
        assert {
            "config.json",
            "model.safetensors",
            "policy_preprocessor.json",
            "policy_postprocessor.json",
        } <= {p.name for p in path.iterdir()}, name
        config = json.loads((path / "config.json").read_text())
        assert config["frame"] == "object", name
    bc = load_file(checkpoints["bc_objc_noise"] / "model.safetensors")
    assert {"network.state_mean", "network.state_std", "network.mlp.0.weight"} <= bc.keys()
    for name in ("knn_objc", "ensemble"):
        tensors = load_file(checkpoints[name] / "model.safetensors")
        assert tensors["index.states"].shape == (dataset.num_frames, 11), name
        assert tensors["index.frame_index"].tolist() == list(range(dataset.num_frames)), name
    assert math.isfinite(load_file(checkpoints["ensemble"] / "model.safetensors")["calibrated_alpha"].item())


@pytest.mark.slow
def test_the_ensembles_training_gives_what_its_two_agents_combine_into(checkpoints):
    """lerobot-train of ensemble.json trains bc_objc_noise.json's BC bit for bit (same config and
    seed) and indexes knn_objc.json's frames: so the pipeline assembles the Ensemble row from those."""
    import draccus
    import torch
    from lerobot.configs import PreTrainedConfig

    from lerobot_chopsticks.policies.bc_knn_ensemble.modeling_bc_knn_ensemble import BCKnnEnsemblePolicy
    from lerobot_chopsticks.policies.knn.modeling_knn import KnnPolicy
    from lerobot_chopsticks.policies.noise_bc.modeling_noise_bc import NoiseBCPolicy

    config = draccus.decode(
        PreTrainedConfig, json.loads((CONFIGS_DIR / "ensemble.json").read_text())["policy"]
    )
    assembled = BCKnnEnsemblePolicy.from_agents(
        config,
        NoiseBCPolicy.from_pretrained(checkpoints["bc_objc_noise"]),
        KnnPolicy.from_pretrained(checkpoints["knn_objc"]),
    )
    assembled.prepare()
    trained = load_file(checkpoints["ensemble"] / "model.safetensors")
    assert assembled.state_dict().keys() == trained.keys()
    for key, value in assembled.state_dict().items():
        assert torch.equal(value, trained[key]), key


@pytest.mark.slow
def test_lerobot_eval_runs_the_checkpoints_in_the_chopsticks_env(clis):
    for name in clis["checkpoints"]:
        info = json.loads((clis["evals"] / f"eval_{name}" / "eval_info.json").read_text())
        assert info["overall"]["n_episodes"] == 2, name


@pytest.mark.slow
def test_lerobot_policies_train_on_a_written_dataset_and_evaluate_in_the_env(clis):
    """ACT and Diffusion Policy from configs/ on a dataset as collect/convert write it: its
    environment_state is the input they need beside the state, and the env provides it."""
    for name, path in clis["chunking"].items():
        config = json.loads((path / "config.json").read_text())
        assert set(config["input_features"]) == {"observation.state", "observation.environment_state"}, name
        info = json.loads((clis["evals"] / f"eval_{name}" / "eval_info.json").read_text())
        assert info["overall"]["n_episodes"] == 1, name
