"""Why are `lerobot-train` BC agents worse than `bc_study.py`'s? Split the two training paths (issue #11).

    eval-checkpoint CKPT TASK   a lerobot-train checkpoint's network rolled out by bc_study's own
                                evaluation (one env, bare network): is it the evaluation?
    study-batches SEED          the noise_bc *policy object* (its forward: loss, noise, buffers)
                                trained by a bare Adam loop on bc_study's batches (sampled with
                                replacement from the object-frame tensors): is it the policy?
    lerobot-batches SEED        the same loop on LeRobot's data path (LeRobotDataset, a shuffling
                                DataLoader, the policy's pre-processor): is it the data path?

Every agent is evaluated on bc_study's 25 validation placements (env seeds 200 000-200 024).
``--run`` is a `lerobot-chopsticks reproduce` output: its cube data and its bc_objc_noise config.
"""

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
import bc_study


def validation(net, task: str) -> dict:
    return bc_study.summarise(bc_study.evaluate(bc_study.Learner(net.eval(), "object"), task, 25))


def policy_for(run: Path, seed: int, meta):
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies import make_policy

    cfg = PreTrainedConfig.from_pretrained(run / "train/bc_objc_noise/cube/checkpoints/last/pretrained_model")
    cfg.pretrained_path = None
    torch.manual_seed(seed)
    return cfg, make_policy(cfg, ds_meta=meta)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=["eval-checkpoint", "study-batches", "lerobot-batches"])
    p.add_argument("args", nargs="+")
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
    seed, root = int(a.args[0]), a.run / "data" / "cube"
    ds = LeRobotDataset("local/chopsticks_cube", root=root)
    cfg, policy = policy_for(a.run, seed, ds.meta)
    opt = torch.optim.Adam(policy.network.parameters(), lr=1e-3)
    policy.train()
    if a.mode == "study-batches":
        demos = bc_study.load_demos(root)
        s, act = bc_study.to_frame(demos.states, demos.actions, "object")
        gen = torch.Generator().manual_seed(seed)
        zeros = torch.zeros(256)
        batches = (
            {OBS_STATE: s[i], ACTION: act[i], "frame_index": zeros, "episode_index": zeros}
            for i in (torch.randint(len(s), (256,), generator=gen) for _ in range(a.steps))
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
    for batch in batches:
        loss, _ = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    print(json.dumps(validation(policy.network, "cube")))


if __name__ == "__main__":
    main()
