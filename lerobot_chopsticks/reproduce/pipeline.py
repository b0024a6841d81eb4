"""``lerobot-chopsticks reproduce --output_dir=DIR``: the paper's Table I, Fig. 4 and Fig. 5 in simulation.

Stages, each resumable (a finished stage leaves ``DIR/stages/<name>.json`` and is skipped when
the command runs again; an unfinished one is redone from scratch: :mod:`.jobs`):

1. ``collect:<object>``        expert demonstrations (``lerobot-chopsticks collect``), one dataset per object
2. ``train:<agent>:<object>:<seed>``  the six agents of Table I (``lerobot-chopsticks train``, which is
                               ``lerobot-train --config_path=configs/<agent>.json --seed=<seed>`` with the
                               frames in memory: the same weights); every network is trained with
                               ``Scale.seeds`` training seeds (:func:`lerobot_chopsticks.seeds.training_seeds`),
                               a k-NN once (its training indexes every frame: nothing is random). The
                               Ensemble of seed s is assembled from the object's bc_objc_noise agent of
                               seed s and its knn_objc (``configs/ensemble.json``'s policy)
3. ``eval:<row>:<object>:<seed>``  grid trials per agent (LeRobot's ``eval_policy``): ``Scale.trials`` for
                               each trained agent, ``Scale.single_trials`` for the rows of one agent
                               (Expert, Replay, the k-NNs), all on the same grid seeds

4. ``noise_gym``               noise injection on the paper's MuJoCo tasks, CS285 experts (noise_gym.json/png)
5. ``report``                  table_1.md/json, heatmaps.png, covariate_shift.png/json

Stages 2-4 share one pool of worker processes, each job queued as soon as the stages it reads
are done (noise_gym, which reads none, first): no core idles at a barrier between stages.

``--extra_agents`` adds rows beside Table I, trained and evaluated in stages 2-3 on the same
trials (added to a finished run, only their stages and the report run):

- ``act``, ``diffusion``: LeRobot's ACT and Diffusion Policy (``configs/act.json``,
  ``configs/diffusion.json``) on the demonstrations (hours per row on a CPU at full scale).
- ``dart``: ``collect_dart:<object>`` collects DART demonstrations (``DART_NOISE`` in the executed
  actions, the expert's clean ones recorded) and BC+ObjC (``configs/bc_objc.json``) trains on them.
- ``dagger``: ``Scale.dagger_rounds`` rounds from the run's BC+ObjC (round 0), one chain per training
  seed: ``dagger:<object>:r:<seed>`` rolls out the agent of round r-1 and appends its states,
  labelled by the expert, to its aggregate (:func:`.aggregate.aggregate`); BC+ObjC trains on it
  from scratch with the same seed.
- each of the two also as the BC of an ensemble with k-NN+ObjC (``configs/ensemble.json``).
- ``stall``: the Ensemble row's agents with the switch chosen on validation (``switch=stall``: the
  k-NN until the robot stalls, then the BC; docs/BEYOND_THE_PAPER.md), assembled, nothing trained.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path

import numpy as np

from lerobot_chopsticks.reproduce.jobs import ExecutorError, Job, Stages, executor, output_to, run_jobs
from lerobot_chopsticks.reproduce.report import OBJECTS
from lerobot_chopsticks.reproduce.rows import EXTRA_AGENTS, ROWS, rows_of_run
from lerobot_chopsticks.seeds import TRAINING_SEED, training_seeds

# The agents' lerobot-train configs, package data (in a checkout also at the root: configs/ links here).
CONFIGS_DIR = Path(str(resources.files("lerobot_chopsticks") / "configs"))
# DART's noise in the executed actions: std of the tip position (m) and of the opening (rad).
DART_NOISE = (0.002, 0.01)
# The trainers of ``--trainer``: the frames in memory (lerobot-chopsticks train) or lerobot-train itself.
TRAINERS = ("memory", "lerobot")


@dataclass(frozen=True)
class Scale:
    """How big a run is: demonstrations, training and evaluation sizes."""

    demos: int  # successful demonstrations per object
    bc_steps: int  # lerobot-train steps of the networks (a k-NN's indexing takes one epoch)
    chunk_steps: int | None  # lerobot-train steps of ACT / Diffusion (None: their configs' own)
    episode_length: int  # evaluation time limit, steps at 100 Hz
    trials: int  # grid trials per trained agent and object (25 visit every cell once)
    single_trials: int  # grid trials of a row of one agent (Row.single_agent) per object
    seeds: int  # training seeds per learned row (its agents)
    noise_gym: str  # size preset of the noise_gym experiment (lerobot_chopsticks.noise_gym.PRESETS)
    dagger_rounds: int  # DAgger rounds after round 0 (--extra_agents=[dagger])
    dagger_episodes: int  # agent rollouts labelled per DAgger round


SCALES = {
    # The paper's scale: 500 demonstrations per object, 15 s per trial; five agents per learned row,
    # each on the paper's 25 grid trials (more seeds narrow a row's interval more than more trials
    # per agent: agents of one row differ by more than the trials' binomial spread); the rows of one
    # agent on four passes over the grid (100 trials, each pass with its own seeds).
    "full": Scale(
        demos=500,
        bc_steps=10000,
        chunk_steps=None,
        episode_length=1500,
        trials=25,
        single_trials=100,
        seeds=5,
        noise_gym="full",
        dagger_rounds=3,
        dagger_episodes=50,
    ),
    # Every row and object, few demonstrations and training steps: minutes, not hours.
    "quick": Scale(
        demos=30,
        bc_steps=1000,
        chunk_steps=200,
        episode_length=1000,
        trials=25,
        single_trials=25,
        seeds=2,
        noise_gym="quick",
        dagger_rounds=1,
        dagger_episodes=10,
    ),
    # The test suite's end-to-end run: seconds per stage.
    "tiny": Scale(
        demos=2,
        bc_steps=20,
        chunk_steps=2,
        episode_length=150,
        trials=2,
        single_trials=2,
        seeds=2,
        noise_gym="tiny",
        dagger_rounds=1,
        dagger_episodes=1,
    ),
}


@dataclass
class ReproduceConfig:
    """The paper's Table I, Fig. 4 and Fig. 5 in simulation; resumable."""

    # where the datasets, agents, evaluations and the report go
    output_dir: Path = Path("outputs/reproduce")
    # run size: full (the paper's), quick (minutes) or tiny (the tests')
    scale: str = "full"
    # parallel processes
    workers: int = min(2, os.cpu_count() or 1)
    # folder of the agents' lerobot-train configs
    configs: Path = CONFIGS_DIR
    # leave out stage 5 (noise injection on the paper's MuJoCo tasks)
    skip_noise_gym: bool = False
    # stage 5's CS285 experts and data (expert_policy_<Env>.npz, expert_data_<Env>-v2.npz);
    # default: ../shared/reference/cs285_hw1 beside a source checkout
    noise_gym_reference: Path | None = None
    # rows beside Table I: act, diffusion (LeRobot's), dart, dagger; e.g. '[dart,dagger]'
    extra_agents: list[str] = field(default_factory=list)
    # training seeds per learned row (default: the scale's; full 5, quick 2)
    seeds: int | None = None
    # memory: lerobot-chopsticks train (the frames in memory; the same weights, ~10x faster);
    # lerobot: lerobot-train itself
    trainer: str = "memory"
    # where the jobs run: local (a pool of `workers` processes) or ray (Ray tasks; the extra [ray])
    jobs: str = "local"
    # the Ray cluster's head (host:port, or auto) for jobs=ray; none: a local Ray of `workers` CPUs
    ray_address: str | None = None

    def __post_init__(self):
        if self.scale not in SCALES:
            raise ValueError(f"scale must be one of {', '.join(SCALES)}; got {self.scale!r}")
        if self.seeds is not None and self.seeds < 1:
            raise ValueError(f"seeds must be at least 1; got {self.seeds}")
        if self.trainer not in TRAINERS:
            raise ValueError(f"trainer must be one of {', '.join(TRAINERS)}; got {self.trainer!r}")
        if not self.skip_noise_gym and not self.noise_gym_folder().is_dir():
            raise ValueError(
                f"noise_gym_reference: no folder {self.noise_gym_folder()} (stage 5 reads the CS285 "
                "experts there): give --noise_gym_reference=PATH or --skip_noise_gym=true"
            )
        if unknown := [a for a in self.extra_agents if a not in EXTRA_AGENTS]:
            raise ValueError(
                f"extra_agents must be among {', '.join(EXTRA_AGENTS)}; got {', '.join(unknown)}"
            )

    def noise_gym_folder(self) -> Path:
        from lerobot_chopsticks.noise_gym.cs285 import REFERENCE_DIR

        return self.noise_gym_reference or REFERENCE_DIR


def dataset_dir(out: Path, obj: str) -> Path:
    return out / "data" / obj


def policy_dir(out: Path, agent: str, obj: str, seed: int = TRAINING_SEED) -> Path:
    return out / "train" / agent / obj / f"seed_{seed}"


def pretrained_path(out: Path, agent: str, obj: str, seed: int = TRAINING_SEED) -> Path:
    return policy_dir(out, agent, obj, seed) / "checkpoints" / "last" / "pretrained_model"


def eval_record(out: Path, row: str, obj: str, seed: int = TRAINING_SEED) -> Path:
    """The evaluation of one agent (``eval/<row>/<obj>/seed_<seed>.json``)."""
    return out / "eval" / row / obj / f"seed_{seed}.json"


def single_agent(agent: str) -> bool:
    """Whether ``agent`` (a row, or a DAgger round's) is one agent whatever the training seeds."""
    return agent in ROWS and ROWS[agent].single_agent


def row_seeds(row: str, seeds: list[int]) -> list[int]:
    """The training seeds of ``row``'s agents: all of ``seeds``, or the first for a row of one agent."""
    return seeds[:1] if single_agent(row) else seeds


def dataset_frames(root: Path) -> int:
    """Frames of the LeRobotDataset at ``root`` (its meta/info.json)."""
    return json.loads((root / "meta" / "info.json").read_text())["total_frames"]


def dart_dir(out: Path, obj: str) -> Path:
    return out / "data_dart" / obj


def dagger_dir(out: Path, obj: str, round_index: int, seed: int = TRAINING_SEED) -> Path:
    """The aggregate DAgger round ``round_index`` of the chain of training seed ``seed`` trains on;
    round 0's is the demonstrations."""
    if round_index == 0:
        return dataset_dir(out, obj)
    return out / "data_dagger" / obj / f"seed_{seed}" / f"round_{round_index}"


def dagger_agent(round_index: int, rounds: int) -> str:
    """The agent of a DAgger round: the run's BC+ObjC for round 0, the row's agent for the last."""
    if round_index == 0:
        return "bc_objc"
    return "bc_objc_dagger" if round_index == rounds else f"bc_objc_dagger_round{round_index}"


def training_source(
    out: Path, agent: str, obj: str, scale: Scale, seed: int = TRAINING_SEED
) -> tuple[str, Path]:
    """The config (``configs/<name>.json``) and the dataset ``agent`` of ``seed`` trains on: its
    row's (:class:`.rows.Row`); a DAgger round's agent trains as the DAgger row, on its round's
    aggregate of the chain of ``seed``."""
    rounds = {dagger_agent(r, scale.dagger_rounds): r for r in range(1, scale.dagger_rounds + 1)}
    if agent in rounds:
        return ROWS["bc_objc_dagger"].config, dagger_dir(out, obj, rounds[agent], seed)
    row = ROWS[agent]
    return row.config, dart_dir(out, obj) if row.data == "dart" else dataset_dir(out, obj)


def expert_labels(out: Path, row: str, obj: str, scale: Scale, seed: int = TRAINING_SEED) -> int:
    """Frames (expert labels) the BC or policy of ``row`` of ``seed`` trained on."""
    trained = ROWS[row].parts[0] if ROWS[row].parts else row
    return dataset_frames(training_source(out, trained, obj, scale, seed)[1])


# --------------------------------------------------------------------------------------- stages
def collect(
    out: Path, obj: str, scale: Scale, workers: int, dart_noise: tuple[float, float] | None = None
) -> dict:
    """Expert demonstrations of ``obj`` (what ``lerobot-chopsticks collect`` does, with its defaults);
    with ``dart_noise``, DART's into ``dart_dir``."""
    from lerobot_chopsticks.data.collect import CollectEnvConfig, collect_dataset

    root = dataset_dir(out, obj) if dart_noise is None else dart_dir(out, obj)
    env_cfg = CollectEnvConfig(task=obj)
    result = collect_dataset(
        env_cfg, scale.demos, root, f"local/chopsticks_{obj}", workers, dart_noise=dart_noise
    )
    print(result.report())
    print(result.holds())
    return {"demos": scale.demos}


def lerobot_train_args(
    config_path: Path,
    dataset_root: Path,
    repo_id: str,
    output_dir: Path,
    job_name: str,
    steps: int | None,
    seed: int | None = None,
) -> list[str]:
    """The ``lerobot-train`` arguments of one training: a config file, the dataset, the sizes and
    the training seed (None: the config's own).

    Networks train for ``steps`` (None: the config's own); a k-NN's training is indexing, one
    epoch. The loader runs in the training process (``num_workers=0``): two trainings already
    share the two cores.
    """
    config = json.loads(config_path.read_text())
    if config["policy"]["type"] == "knn":
        steps = -(-dataset_frames(dataset_root) // config["batch_size"])
    return [
        f"--config_path={config_path}",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={dataset_root}",
        f"--output_dir={output_dir}",
        f"--job_name={job_name}",
        *([f"--steps={steps}"] if steps is not None else []),
        *([f"--seed={seed}"] if seed is not None else []),
        "--num_workers=0",
        "--save_checkpoint=true",
    ]


def train_args(
    out: Path, agent: str, obj: str, scale: Scale, configs: Path, seed: int = TRAINING_SEED
) -> list[str]:
    """The ``lerobot-train`` arguments of one agent (of Table I, or beside it) on one object."""
    config, data = training_source(out, agent, obj, scale, seed)
    return lerobot_train_args(
        configs / f"{config}.json",
        data,
        f"local/chopsticks_{obj}",
        policy_dir(out, agent, obj, seed),
        f"{agent}_{obj}_seed{seed}",
        scale.chunk_steps if agent in ROWS and ROWS[agent].chunking else scale.bc_steps,
        seed,
    )


def train(
    out: Path, agent: str, obj: str, scale: Scale, configs: Path, seed: int, trainer: str = "memory"
) -> dict:
    """Train one agent; its log goes to ``logs/``."""
    args = train_args(out, agent, obj, scale, configs, seed)
    log = out / "logs" / f"train_{agent}_{obj}_seed{seed}.log"
    return run_training(args, log, pretrained_path(out, agent, obj, seed), trainer)


def run_training(args: list[str], log: Path, checkpoint: Path, trainer: str = "memory") -> dict:
    """``lerobot-train`` (its ``main``; ``trainer="lerobot"``) or ``lerobot-chopsticks train``
    (``"memory"``: the same flags, the same weights, the frames in memory), run in this worker
    process so that the imports are paid once per worker, not once per training; raises unless it
    wrote ``checkpoint``."""
    if trainer == "memory":
        from lerobot_chopsticks.training.train import main

        command = "lerobot-chopsticks train"
    else:
        from lerobot.scripts.lerobot_train import main

        command = "lerobot-train"
    argv = sys.argv
    try:
        with output_to(log):
            print(f"{command} " + " ".join(args), flush=True)
            sys.argv = [command, *args]
            main()
    finally:
        sys.argv = argv
    if not checkpoint.is_dir():
        raise RuntimeError(f"{command} wrote no checkpoint {checkpoint}; see {log}")
    return {"command": f"{command} " + " ".join(args)}


def assemble_ensemble(out: Path, obj: str, configs: Path, name: str, seed: int = TRAINING_SEED) -> dict:
    """The ensemble row ``name``'s agent of ``seed`` on ``obj``: its BC row's agent of that seed and
    its k-NN (one agent: its first seed's) (:func:`save_ensemble`), with the row's switch. The
    paper's ensemble combines bc_objc_noise and knn_objc, which ensemble.json describes; the DART and
    DAgger ensembles take their BC's own settings (``Row.own_bc_settings``: BC+ObjC's, without noise)."""
    row = ROWS[name]
    bc, knn = row.parts
    bc_path, knn_path = pretrained_path(out, bc, obj, seed), pretrained_path(out, knn, obj)
    log = out / "logs" / f"train_{name}_{obj}_seed{seed}.log"
    target = pretrained_path(out, name, obj, seed)
    return save_ensemble(
        configs / "ensemble.json", bc_path, knn_path, target, log, row.own_bc_settings, row.switch
    )


def save_ensemble(
    config_path: Path,
    bc_path: Path,
    knn_path: Path,
    target: Path,
    log: Path,
    bc_from_agent: bool = False,
    switch: str | None = None,
) -> dict:
    """``config_path``'s ensemble policy over the BC and k-NN checkpoints, saved at ``target`` as
    lerobot-train saves a checkpoint (lerobot-eval loads it). With the config's BC settings,
    lerobot-train of the config would train the same BC network bit for bit (same config, seed and
    data) and index the same frames; ``bc_from_agent`` takes them from the BC checkpoint instead;
    ``switch``, if given, replaces the config's rule."""
    import draccus
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies import make_pre_post_processors

    from lerobot_chopsticks.policies.bc_knn_ensemble.modeling_bc_knn_ensemble import BCKnnEnsemblePolicy
    from lerobot_chopsticks.policies.common.settings import BCSettings
    from lerobot_chopsticks.policies.knn.modeling_knn import KnnPolicy
    from lerobot_chopsticks.policies.noise_bc.modeling_noise_bc import NoiseBCPolicy

    with output_to(log):
        print(f"the ensemble of {config_path}: BC {bc_path}, k-NN {knn_path}", flush=True)
        config = draccus.decode(PreTrainedConfig, json.loads(config_path.read_text())["policy"])
        bc, knn = NoiseBCPolicy.from_pretrained(bc_path), KnnPolicy.from_pretrained(knn_path)
        if bc_from_agent:
            config.bc = replace(config.bc, **{f.name: getattr(bc.config, f.name) for f in fields(BCSettings)})
        if switch is not None:
            config = replace(config, switch=switch)
        ensemble = BCKnnEnsemblePolicy.from_agents(config, bc, knn)
        ensemble.save_pretrained(target)  # calibrates alpha
        for processor in make_pre_post_processors(ensemble.config):
            processor.save_pretrained(target)
    return {"config": str(config_path), "bc": str(bc_path), "knn": str(knn_path), "alpha": ensemble.alpha}


def evaluate(out: Path, row: str, obj: str, scale: Scale, seed: int = TRAINING_SEED) -> dict:
    """Evaluate ``row``'s agent of ``seed`` on one object: ``eval_record``, and for the first seed
    the visited states (``eval/<row>/<obj>_states.npy``, Fig. 4's, which does not grow with seeds)."""
    from lerobot_chopsticks.reproduce.evaluate import evaluate_policy, replay_demonstrations

    trials = scale.single_trials if single_agent(row) else scale.trials
    with output_to(out / "logs" / f"eval_{row}_{obj}_seed{seed}.log"):
        if row == "replay":
            result = replay_demonstrations(obj, dataset_dir(out, obj), trials, scale.episode_length)
        else:
            path = None if row == "expert" else pretrained_path(out, row, obj, seed)
            result = evaluate_policy(obj, path, trials, scale.episode_length)
    record = eval_record(out, row, obj, seed)
    record.parent.mkdir(parents=True, exist_ok=True)
    if seed == TRAINING_SEED:
        np.save(out / "eval" / row / f"{obj}_states.npy", result.states.astype(np.float32))
    record.write_text(json.dumps({"training_seed": seed, **result.to_json()}, indent=2))
    return {"success_rate": result.success_rate}


def dagger_round(out: Path, obj: str, round_index: int, scale: Scale, seed: int = TRAINING_SEED) -> dict:
    """DAgger round ``round_index`` of ``obj`` in the chain of ``seed``: the previous round's agent
    rolled out and labelled."""
    from lerobot_chopsticks.reproduce.aggregate import aggregate

    previous = dagger_agent(round_index - 1, scale.dagger_rounds)
    with output_to(out / "logs" / f"dagger_{obj}_round{round_index}_seed{seed}.log"):
        return aggregate(
            obj,
            pretrained_path(out, previous, obj, seed),
            dagger_dir(out, obj, round_index - 1, seed),
            dagger_dir(out, obj, round_index, seed),
            f"local/chopsticks_{obj}",
            round_index,
            scale.dagger_episodes,
            scale.episode_length,
        )


def load_records(out: Path, rows: list[str], seeds: list[int]) -> dict[str, dict[str, list[dict]]]:
    """The evaluation records of ``rows``: row -> object -> one record per agent, in seed order."""
    return {
        row: {
            obj: [json.loads(eval_record(out, row, obj, s).read_text()) for s in row_seeds(row, seeds)]
            for obj in OBJECTS
        }
        for row in rows
    }


def report(out: Path, rows: list[str], scale: Scale, seeds: list[int]) -> str:
    """Table I, the heatmaps and Fig. 4 of the evaluations of ``rows`` (Fig. 4 of each row's first
    agent: what it measures, one agent's rollouts against the demonstrations, does not grow with
    the seeds)."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.utils.constants import OBS_STATE

    from lerobot_chopsticks.reproduce.report import plot_heatmaps, plot_shift, shift_table, write_table

    records = load_records(out, rows, seeds)
    beside = [row for row in rows if ROWS[row].extra is not None]
    labels = {
        row: {obj: round(np.mean([expert_labels(out, row, obj, scale, s) for s in seeds])) for obj in OBJECTS}
        for row in beside
    }
    markdown = write_table(records, out, labels)
    plot_heatmaps(records, out / "heatmaps.png")
    demo_states = {
        obj: LeRobotDataset(
            repo_id=f"local/chopsticks_{obj}", root=dataset_dir(out, obj)
        ).hf_dataset.with_format("numpy")[:][OBS_STATE]
        for obj in OBJECTS
    }
    states = {
        row: {obj: np.load(out / "eval" / row / f"{obj}_states.npy") for obj in OBJECTS} for row in rows
    }
    shift = shift_table(states, demo_states)
    (out / "covariate_shift.json").write_text(json.dumps(shift, indent=2))
    plot_shift(states, demo_states, shift, out / "covariate_shift.png")
    return markdown


def stage_times(out: Path) -> dict[str, dict]:
    """Where a run's time went: per kind of stage (``collect``, ``train`` of a network, of a k-NN,
    an ensemble's assembly, ``dagger`` rollouts, ``eval``, ...), how many, their seconds in all
    and the shortest and longest (a stage's own time in its worker, from its record)."""
    kinds: dict[str, list[float]] = {}
    for record in sorted((out / "stages").glob("*.json")):
        found = json.loads(record.read_text())
        kind = found["stage"].split(":")[0]
        if kind == "train":
            agent = found["stage"].split(":")[1]
            kind = (
                "train (k-NN)" if agent.startswith("knn") else "ensemble" if "ensemble" in agent else "train"
            )
        kinds.setdefault(kind, []).append(found["seconds"])
    return {
        kind: {"stages": len(t), "seconds": round(sum(t), 1), "min": min(t), "max": max(t)}
        for kind, t in kinds.items()
    }


def noise_gym(out: Path, scale: Scale, reference: Path) -> dict:
    from lerobot_chopsticks.noise_gym import PRESETS, run_noise_experiment

    with output_to(out / "logs" / "noise_gym.log"):
        result = run_noise_experiment(out / "noise_gym", **PRESETS[scale.noise_gym], reference_dir=reference)
    return {"tasks": sorted(result["tasks"])}


# --------------------------------------------------------------------------------------- driver
def run(cfg: ReproduceConfig) -> int:
    scale = SCALES[cfg.scale]
    # Ray's workers may run in another directory (a ray start head's): the jobs get absolute paths.
    out = cfg.output_dir.resolve() if cfg.jobs == "ray" else cfg.output_dir
    out.mkdir(parents=True, exist_ok=True)
    (out / "scale.json").write_text(json.dumps({"scale": cfg.scale, **asdict(scale)}, indent=2))
    stages = Stages(out)
    start = time.perf_counter()

    extra = cfg.extra_agents
    for obj in OBJECTS:
        stages.run(
            f"collect:{obj}", lambda obj=obj: collect(out, obj, scale, cfg.workers), [dataset_dir(out, obj)]
        )
        if "dart" in extra:
            stages.run(
                f"collect_dart:{obj}",
                lambda obj=obj: collect(out, obj, scale, cfg.workers, DART_NOISE),
                [dart_dir(out, obj)],
            )

    # One pool for everything after the collection; a job starts once what it reads is done.
    # noise_gym, the longest job and independent of the rest, goes first.
    noise_jobs = (
        []
        if cfg.skip_noise_gym
        else [Job("noise_gym", noise_gym, (out, scale, cfg.noise_gym_folder()), (out / "noise_gym",))]
    )
    run_rows = rows_of_run(extra)
    seeds = training_seeds(cfg.seeds or scale.seeds)
    # Trained on data the collection wrote (BC+ObjC first: it starts the DAgger chains); then the
    # DAgger rounds and the ensembles. An interrupted training restarts from scratch.
    trained = [r.key for r in run_rows if r.config and r.data != "dagger"]
    trained.sort(key=lambda agent: agent != "bc_objc")
    train_jobs = [
        Job(
            f"train:{a}:{o}:{s}",
            train,
            (out, a, o, scale, cfg.configs, s, cfg.trainer),
            (policy_dir(out, a, o, s),),
        )
        for s in seeds
        for a in trained
        for o in OBJECTS
        if s in row_seeds(a, seeds)
    ]
    rounds = scale.dagger_rounds if "dagger" in extra else 0
    for s in seeds:
        for o in OBJECTS:
            for r in range(1, rounds + 1):
                agent, previous = dagger_agent(r, rounds), dagger_agent(r - 1, rounds)
                train_jobs += [
                    Job(
                        f"dagger:{o}:{r}:{s}",
                        dagger_round,
                        (out, o, r, scale, s),
                        (dagger_dir(out, o, r, s),),
                        (f"train:{previous}:{o}:{s}",),
                    ),
                    Job(
                        f"train:{agent}:{o}:{s}",
                        train,
                        (out, agent, o, scale, cfg.configs, s, cfg.trainer),
                        (policy_dir(out, agent, o, s),),
                        (f"dagger:{o}:{r}:{s}",),
                    ),
                ]
    ensemble_jobs = [
        Job(
            f"train:{r.key}:{o}:{s}",
            assemble_ensemble,
            (out, o, cfg.configs, r.key, s),
            (policy_dir(out, r.key, o, s),),
            (f"train:{r.parts[0]}:{o}:{s}", f"train:{r.parts[1]}:{o}:{seeds[0]}"),
        )
        for s in seeds
        for r in run_rows
        if r.parts
        for o in OBJECTS
    ]
    rows = [r.key for r in run_rows]
    eval_jobs = [
        Job(
            f"eval:{row}:{o}:{s}",
            evaluate,
            (out, row, o, scale, s),
            after=() if row in ("expert", "replay") else (f"train:{row}:{o}:{s}",),
        )
        for s in seeds
        for row in rows
        for o in OBJECTS
        if s in row_seeds(row, seeds)
    ]
    try:
        with executor(cfg.jobs, cfg.workers, cfg.ray_address) as pool:
            run_jobs(pool, stages, noise_jobs + train_jobs + ensemble_jobs + eval_jobs, "train, evaluate")
    except ExecutorError as err:
        print(f"lerobot-chopsticks reproduce: {err}", file=sys.stderr)
        return 2

    # Redone when its rows change (extra agents added or left out).
    stages.run(
        "report", lambda: {"table": report(out, rows, scale, seeds)}, inputs={"rows": rows, "seeds": seeds}
    )
    print(
        f"\nTable I (success %, simulation / paper), {cfg.scale} scale, {len(seeds)} training seeds, "
        f"{time.perf_counter() - start:.0f} s:\n"
    )
    print((out / "table_1.md").read_text())
    (out / "stage_times.json").write_text(json.dumps(stage_times(out), indent=2))
    noise = "" if cfg.skip_noise_gym else ", noise_gym/"
    print(
        f"Outputs in {out}: table_1.md/json, heatmaps.png, covariate_shift.png/json, stage_times.json{noise}"
    )
    return 0
