"""``lerobot-chopsticks train``: ``lerobot-train``'s training, its data read from memory.

The same config and flags as ``lerobot-train`` (LeRobot's ``TrainPipelineConfig``, parsed by its
``parser.wrap``), and the same pieces in the same order: ``set_seed``, LeRobot's dataset factory,
``make_policy``, ``make_pre_post_processors``, ``make_optimizer_and_scheduler``, its
``EpisodeAwareSampler`` and ``DataLoader`` prepared by ``accelerate``, its ``update_policy`` and
``save_checkpoint``. Only the dataset the loader reads is :class:`~.memory.InMemoryFrames` (one
index per batch instead of a formatted row per frame), so a training with the same config and
seed gives the same weights as ``lerobot-train`` (``tests/test_training.py``) several times faster
(``benchmarks/bench_train.py``), and its checkpoints are ``lerobot-train``'s: ``lerobot-eval
--policy.path`` and ``lerobot-train --resume`` read them.

What only ``lerobot-train`` does is refused with a message that says so: datasets with images,
videos or language, streaming, a held-out split, evaluation in an env during training, resuming,
fine-tuning a pretrained policy, PEFT, sample weighting, reward models, pushing to the Hub.
"""

import logging
import sys
import time

import torch
from lerobot.configs import parser
from lerobot.configs.train import TrainPipelineConfig

from lerobot_chopsticks.training.memory import (
    InMemoryFrames,
    NotSupportedError,
    VectorisedEpisodeSampler,
    collate_batch,
)


def unsupported(cfg: TrainPipelineConfig) -> list[str]:
    """The settings of ``cfg`` only ``lerobot-train`` handles."""
    checks = {
        "--resume": cfg.resume,
        "--dataset.streaming": cfg.dataset.streaming,
        "--dataset.eval_split": cfg.dataset.eval_split > 0,
        "--env (evaluation during training)": cfg.env is not None and cfg.env_eval_freq > 0,
        "--policy.path (fine-tuning)": cfg.policy is not None and cfg.policy.pretrained_path is not None,
        "--peft": cfg.peft is not None,
        "--sample_weighting": cfg.sample_weighting is not None,
        "--reward_model": cfg.is_reward_model_training,
        "--policy.push_to_hub": cfg.policy is not None and getattr(cfg.policy, "push_to_hub", False),
        "--save_checkpoint_to_hub": cfg.save_checkpoint_to_hub,
        "--policy.use_amp / dtype (mixed precision)": getattr(cfg.policy, "use_amp", False)
        or getattr(cfg.policy, "dtype", "float32") != "float32",
    }
    return [flag for flag, used in checks.items() if used]


def train(cfg: TrainPipelineConfig) -> None:
    """Train ``cfg``'s policy as ``lerobot-train`` does (see the module's docstring)."""
    from accelerate import Accelerator
    from accelerate.utils import DistributedDataParallelKwargs
    from lerobot.common.train_utils import (
        get_step_checkpoint_dir,
        save_checkpoint,
        should_save_checkpoint,
        update_last_checkpoint,
    )
    from lerobot.datasets.factory import make_train_eval_datasets
    from lerobot.optim.factory import make_optimizer_and_scheduler
    from lerobot.policies import make_policy, make_pre_post_processors
    from lerobot.scripts.lerobot_train import update_policy
    from lerobot.utils.logging_utils import AverageMeter, MetricsTracker
    from lerobot.utils.random_utils import set_seed
    from lerobot.utils.utils import cycle, init_logging
    from tqdm import tqdm

    cfg.validate()
    if refused := unsupported(cfg):
        raise NotSupportedError(
            f"lerobot-chopsticks train does not support {', '.join(refused)}: use lerobot-train "
            "with the same flags"
        )
    # lerobot-train's accelerator, full precision; ``--num_workers`` is not used: the frames are in
    # memory, there is nothing for worker processes to load.
    accelerator = Accelerator(
        step_scheduler_with_optimizer=False,
        kwargs_handlers=[DistributedDataParallelKwargs(find_unused_parameters=True)],
        cpu=cfg.policy.device == "cpu",
    )
    init_logging(accelerator=accelerator)
    if cfg.seed is not None:
        set_seed(cfg.seed, accelerator=accelerator)
    dataset, _ = make_train_eval_datasets(cfg)
    frames = InMemoryFrames(dataset)
    policy = make_policy(cfg=cfg.policy, ds_meta=dataset.meta, rename_map=cfg.rename_map)
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=cfg.policy, pretrained_path=None, dataset_stats=dataset.meta.stats
    )
    optimizer, lr_scheduler = make_optimizer_and_scheduler(cfg, policy)
    sampler = VectorisedEpisodeSampler(
        dataset.meta.episodes["dataset_from_index"],
        dataset.meta.episodes["dataset_to_index"],
        episode_indices_to_use=dataset.episodes,
        drop_n_last_frames=getattr(cfg.policy, "drop_n_last_frames", 0),
        shuffle=True,
        seed=cfg.seed if cfg.seed is not None else 0,
        absolute_to_relative_idx=dataset.absolute_to_relative_idx,
    )
    dataloader = torch.utils.data.DataLoader(
        frames, batch_size=cfg.batch_size, sampler=sampler, drop_last=False, collate_fn=collate_batch
    )
    # The loader is not handed to accelerate (lerobot-train's is): its batches are on the CPU
    # already, and its per-batch device transfer walks the 256 task strings one by one.
    policy, optimizer, lr_scheduler = accelerator.prepare(policy, optimizer, lr_scheduler)
    batches = cycle(dataloader)
    policy.train()
    metrics = {
        "loss": AverageMeter("loss", ":.3f"),
        "grad_norm": AverageMeter("grdn", ":.3f"),
        "lr": AverageMeter("lr", ":0.1e"),
        "update_s": AverageMeter("updt_s", ":.4f"),
        "dataloading_s": AverageMeter("data_s", ":.4f"),
    }
    tracker = MetricsTracker(
        cfg.batch_size, dataset.num_frames, dataset.num_episodes, metrics, accelerator=accelerator
    )
    logging.info(
        f"lerobot-chopsticks train: {cfg.policy.type}, {cfg.steps} steps of {cfg.batch_size} frames of "
        f"{dataset.num_frames} in memory ({dataset.num_episodes} episodes) -> {cfg.output_dir}"
    )
    for step in tqdm(range(1, cfg.steps + 1), desc="Training", unit="step"):
        start = time.perf_counter()
        batch = preprocessor(next(batches))
        tracker.dataloading_s = time.perf_counter() - start
        tracker, _ = update_policy(
            tracker,
            policy,
            batch,
            optimizer,
            cfg.optimizer.grad_clip_norm,
            accelerator=accelerator,
            lr_scheduler=lr_scheduler,
        )
        tracker.step()
        if cfg.log_freq > 0 and step % cfg.log_freq == 0:
            logging.info(tracker)
            tracker.reset_averages()
        if cfg.save_checkpoint and should_save_checkpoint(step, cfg.save_freq, cfg.steps):
            checkpoint_dir = get_step_checkpoint_dir(cfg.output_dir, cfg.steps, step)
            save_checkpoint(
                checkpoint_dir=checkpoint_dir,
                step=step,
                cfg=cfg,
                policy=accelerator.unwrap_model(policy),
                optimizer=optimizer,
                scheduler=lr_scheduler,
                preprocessor=preprocessor,
                postprocessor=postprocessor,
                num_processes=accelerator.num_processes,
                batch_size=cfg.batch_size,
            )
            update_last_checkpoint(checkpoint_dir)
    logging.info("End of training")
    accelerator.end_training()


# No ``from __future__ import annotations`` here: parser.wrap reads the annotation as a class.
@parser.wrap()
def _parse_and_train(cfg: TrainPipelineConfig) -> None:
    train(cfg)


def main() -> None:
    """The ``lerobot-chopsticks train`` command: ``lerobot-train``'s flags (``--config_path=...``),
    parsed from ``sys.argv`` after LeRobot's policies and the installed plugins registered their
    config types, as ``lerobot-train`` does."""
    import lerobot.policies  # noqa: F401  (registers LeRobot's own policy configs: act, diffusion, ...)
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    try:
        _parse_and_train()
    except NotSupportedError as err:
        print(f"lerobot-chopsticks train: error: {err}", file=sys.stderr)
        sys.exit(2)
