"""Why are `lerobot-train` BC agents worse than `bc_study.py`'s? Split the two training paths (issue #11).

    eval-checkpoint CKPT TASK   a lerobot-train checkpoint's network rolled out by bc_study's own
                                evaluation (one env, bare network): is it the evaluation?
    study-batches SEED          the noise_bc *policy object* (its forward: loss, noise, buffers)
                                trained by a bare Adam loop on bc_study's batches (sampled with
                                replacement from the object-frame tensors): is it the policy?
    lerobot-batches SEED        the same loop on LeRobot's data path (LeRobotDataset, a shuffling
                                DataLoader, the policy's pre-processor): is it the data path?
    step-identity               lerobot-train's own first update (its batch, RNG state, policy and
                                optimizer captured from inside `update_policy`) against the same
                                update done by hand: do the two trainers differ in any step?

Every agent of the first three modes is evaluated on bc_study's 25 validation placements (env seeds 200 000-200 024).
``--run`` is a `lerobot-chopsticks reproduce` output: its cube data and its bc_objc_noise config.
"""

import argparse
import json
import sys
from pathlib import Path

import torch
from common.bc_trainer import Learner
from common.demos import load_demos, to_frame
from common.rollouts import evaluate, summarise

from lerobot_chopsticks.training.minibatch import fit, uniform_rows


def validation(net, task: str) -> dict:
    return summarise(evaluate(Learner(net.eval(), "object"), task, 25))


def policy_for(run: Path, seed: int, meta):
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies import make_policy

    cfg = PreTrainedConfig.from_pretrained(run / "train/bc_objc_noise/cube/checkpoints/last/pretrained_model")
    cfg.pretrained_path = None
    torch.manual_seed(seed)
    return cfg, make_policy(cfg, ds_meta=meta)


def step_identity(root: Path) -> dict:
    """Run lerobot-train for one step (configs/bc_objc_noise.json), capturing the inputs of its
    update; redo that update with a bare Adam and LeRobot's clipping from the same RNG state."""
    import copy
    import tempfile

    from lerobot.scripts import lerobot_train
    from lerobot.utils.constants import ACTION, OBS_STATE

    from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR

    captured = {}
    update_policy = lerobot_train.update_policy

    def spy(tracker, policy, batch, optimizer, grad_clip_norm, *args, **kwargs):
        captured.update(
            batch={k: v.clone() if torch.is_tensor(v) else v for k, v in batch.items()},
            before=copy.deepcopy(policy.state_dict()),
            rng=torch.get_rng_state(),
            clip=grad_clip_norm,
            policy=policy,
        )
        out = update_policy(tracker, policy, batch, optimizer, grad_clip_norm, *args, **kwargs)
        captured["after"] = copy.deepcopy(policy.state_dict())
        return out

    argv = sys.argv
    with tempfile.TemporaryDirectory() as tmp:
        sys.argv = [
            "lerobot-train",
            f"--config_path={CONFIGS_DIR / 'bc_objc_noise.json'}",
            "--dataset.repo_id=local/chopsticks_cube",
            f"--dataset.root={root}",
            f"--output_dir={tmp}/out",
            "--steps=1",
            "--num_workers=0",
            "--save_checkpoint=false",
        ]
        lerobot_train.update_policy = spy
        try:
            lerobot_train.main()
        finally:
            lerobot_train.update_policy, sys.argv = update_policy, argv
    batch, policy = captured["batch"], captured["policy"]
    demos = load_demos(root)
    states, actions = to_frame(demos.states, demos.actions, "object")
    rows = batch["index"].long()
    policy.load_state_dict(captured["before"])
    torch.set_rng_state(captured["rng"])
    opt = torch.optim.Adam(policy.parameters(), lr=policy.config.optimizer_lr)
    policy.train()
    loss, _ = policy.forward(batch)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(policy.parameters(), captured["clip"])
    opt.step()
    return {
        "batch_state_vs_bc_study": (batch[OBS_STATE] - states[rows]).abs().max().item(),
        "batch_action_vs_bc_study": (batch[ACTION] - actions[rows]).abs().max().item(),
        "state_std_vs_bc_study": (policy.network.state_std - states.std(0)).abs().max().item(),
        "update_by_hand_vs_lerobot_train": max(
            (v - captured["after"][k]).abs().max().item() for k, v in policy.state_dict().items()
        ),
        "size_of_the_update": max(
            (captured["after"][k] - v).abs().max().item() for k, v in captured["before"].items()
        ),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=["eval-checkpoint", "study-batches", "lerobot-batches", "step-identity"])
    p.add_argument("args", nargs="*")
    p.add_argument("--run", type=Path, default=Path("outputs/reproduce"))
    p.add_argument("--steps", type=int, default=10_000)
    a = p.parse_args()
    from lerobot.datasets import LeRobotDataset
    from lerobot.utils.constants import ACTION, OBS_STATE

    if a.mode == "eval-checkpoint":
        from lerobot_chopsticks.envs import ChopsticksEnvConfig
        from lerobot_chopsticks.reproduce.evaluate import load_policy

        path, task = Path(a.args[0]), a.args[1]
        policy = load_policy(ChopsticksEnvConfig(task=task), path)[1]
        print(json.dumps(validation(policy.network, task)))
        return
    if a.mode == "step-identity":
        print(json.dumps(step_identity(a.run / "data" / "cube"), indent=1))
        return
    seed, root = int(a.args[0]), a.run / "data" / "cube"
    ds = LeRobotDataset("local/chopsticks_cube", root=root)
    cfg, policy = policy_for(a.run, seed, ds.meta)
    opt = torch.optim.Adam(policy.network.parameters(), lr=1e-3)
    policy.train()
    if a.mode == "study-batches":
        demos = load_demos(root)
        s, act = to_frame(demos.states, demos.actions, "object")
        zeros = torch.zeros(256)
        batches = (
            {OBS_STATE: s[i], ACTION: act[i], "frame_index": zeros, "episode_index": zeros}
            for i in uniform_rows(len(s), 256, a.steps, torch.Generator().manual_seed(seed))
        )
    else:
        from lerobot.policies import make_pre_post_processors

        pre, _ = make_pre_post_processors(policy_cfg=cfg, dataset_stats=ds.meta.stats)
        loader = torch.utils.data.DataLoader(ds, batch_size=256, shuffle=True, drop_last=True)

        def lerobot_batches():
            n = 0
            while True:
                for batch in loader:
                    yield pre(batch)
                    n += 1
                    if n == a.steps:
                        return

        batches = lerobot_batches()
    fit(lambda batch: policy.forward(batch)[0], opt, batches)
    print(json.dumps(validation(policy.network, "cube")))


if __name__ == "__main__":
    main()
