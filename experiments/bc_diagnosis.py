"""Where a trained agent parts from the expert: when does it start closing the sticks, and why?

    .venv/bin/python experiments/bc_diagnosis.py --run outputs/reproduce --agent bc_objc --task cube

Two measurements of an agent trained by ``lerobot-chopsticks reproduce``:

- rollouts on the Table I grid (same seeds, model error on; ``--placement random``: random
  placements from seed VALIDATION_START_SEED, for comparing variants away from the test grid)
  while a mean-style scripted expert
  labels every visited state (DAgger-style: recorded, never executed). An episode's closing onset
  is its first step whose commanded opening is ``CLOSE_DROP`` below the expert's "open" command
  (the demonstrations' first); reported: success, the tip's height above the object there, and
  the expert's phase there (``approach``/``descend``: the agent closes where the expert would not).
  The demonstrations get the same onset measure.
- the opening feedback: on demonstration states where the expert commands "open" and the sticks
  are open, lower only the state's opening by ``delta`` and read the commanded opening. The joint
  servo makes the next opening follow the command, so a response below ``open - delta`` means a
  small dip grows by itself: the agent closes the sticks wherever it is.

For ``bc_knn_ensemble`` agents each episode also gets its share of k-NN steps and its number of
switches from BC to k-NN (the paper: "almost all rollouts trigger the non-parametric method").
Writes all of it as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lerobot_chopsticks.layout import OBJECT, OPENING, POS

CLOSE_DROP = 0.02  # rad
from lerobot_chopsticks.seeds import VALIDATION_START_SEED  # noqa: E402  (random placements, never the grid)

DELTAS = (0.0, 0.005, 0.01, 0.02, 0.03)  # rad by which the state's opening is lowered


def onset(commanded_opening: np.ndarray, opened: float) -> int | None:
    """First step whose commanded opening is CLOSE_DROP below ``opened``."""
    below = np.flatnonzero(commanded_opening < opened - CLOSE_DROP)
    return int(below[0]) if below.size else None


def height_above_object(state: np.ndarray) -> float:
    """Tip height above the object's centre (mm)."""
    return 1000.0 * float(state[POS][2] - state[OBJECT][2])


class Agent:
    """A ``reproduce`` checkpoint with its processors: states (B, 11) -> commands (B, 8)."""

    def __init__(self, task: str, policy_path: Path):
        from lerobot_chopsticks.envs import ChopsticksEnvConfig
        from lerobot_chopsticks.reproduce.evaluate import KnnTrace, load_policy

        _, self.policy, self.pre, self.post = load_policy(ChopsticksEnvConfig(task=task), policy_path)
        self.trace = KnnTrace(self.policy) if hasattr(self.policy, "last_used_knn") else None

    def knn_report(self) -> dict:
        """The ensemble's use of its k-NN in the running episode ({} for the other policies)."""
        if self.trace is None:
            return {}
        self.trace.close_batch()
        return self.trace.episode_reports()[-1]

    def reset(self) -> None:
        for part in (self.policy, self.pre, self.post):
            part.reset()

    def __call__(self, states: np.ndarray) -> np.ndarray:
        import torch
        from lerobot.utils.constants import OBS_STATE

        with torch.no_grad():
            batch = self.pre({OBS_STATE: torch.as_tensor(states, dtype=torch.float32).reshape(-1, 11)})
            return self.post(self.policy.select_action(batch)).numpy()


def rollout(agent: Agent, env, index: int, opened: float) -> dict:
    """One episode of ``env`` (a ChopsticksEnv) with the agent; the expert only labels."""
    from lerobot_chopsticks.reproduce.evaluate import EVAL_START_SEED
    from lerobot_chopsticks.sim.expert import ScriptedExpert

    expert = ScriptedExpert(env.task, seed=None)
    seed = (EVAL_START_SEED if env.placement == "grid" else VALIDATION_START_SEED) + index
    obs, _ = env.reset(seed=seed)
    agent.reset()
    states, commands, phases = [], [], []
    done = False
    while not done:
        state = obs["agent_pos"]
        expert.act(state)  # only for its phase at this state
        action = agent(state)[0]
        states.append(state)
        commands.append(action)
        phases.append(expert.phase)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    step = onset(np.array(commands)[:, OPENING], opened)
    ensemble_report = agent.knn_report()
    return {
        "seed": seed,
        "success": bool(info["is_success"]),
        "onset_step": step,
        "onset_height_mm": None if step is None else round(height_above_object(states[step]), 1),
        "expert_phase_at_onset": None if step is None else phases[step],
        **{
            key: ensemble_report[key] for key in ("knn_fraction", "switches_to_knn") if key in ensemble_report
        },
    }


def opening_response(agent: Agent, states: np.ndarray) -> dict[str, float]:
    """Median commanded opening when the states' opening is lowered by each of DELTAS."""
    response = {}
    for delta in DELTAS:
        lowered = states.copy()
        lowered[:, OPENING] -= delta
        commands = []
        for i in range(0, len(lowered), 256):
            agent.reset()  # a k-NN's history: each probe state starts an episode
            commands.append(agent(lowered[i : i + 256]))
        commands = np.concatenate(commands)
        response[f"{delta:g}"] = round(float(np.median(commands[:, OPENING])), 4)
    return response


def demonstrations(dataset_root: Path, episodes: int) -> tuple[float, list[float], np.ndarray]:
    """The demonstrations' "open" command (median first command), their onset heights (mm) and
    their open states (command and state within 5 mrad of "open"), from the first ``episodes``."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.utils.constants import ACTION, OBS_STATE

    frames = LeRobotDataset(repo_id=dataset_root.name, root=dataset_root).hf_dataset.with_format("numpy")[:]
    states, actions = frames[OBS_STATE], frames[ACTION]
    rows = [np.flatnonzero(frames["episode_index"] == index) for index in range(episodes)]
    opened = float(np.median([actions[r[0], OPENING] for r in rows]))
    heights = []
    for r in rows:
        step = onset(actions[r, OPENING], opened)
        if step is not None:
            heights.append(height_above_object(states[r[step]]))
    mine = np.concatenate(rows)
    is_open = (np.abs(actions[mine, OPENING] - opened) < 0.005) & (
        np.abs(states[mine, OPENING] - opened) < 0.005
    )
    return opened, heights, states[mine][is_open]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, default=Path("outputs/reproduce"), help="a reproduce output dir")
    parser.add_argument("--agent", default="bc_objc", help="agent folder under RUN/train")
    parser.add_argument("--task", default="cube", choices=["cube", "ball20", "ball14"])
    parser.add_argument(
        "--episodes", type=int, default=25, help="rollouts (grid: cells 0..N-1) and demos used"
    )
    parser.add_argument("--placement", choices=["grid", "random"], default="grid")
    parser.add_argument("--episode-length", type=int, default=1500)
    parser.add_argument(
        "--out", type=Path, help="JSON output (default RUN/diagnosis/AGENT_TASK[_random].json)"
    )
    args = parser.parse_args()

    import torch
    from tqdm import tqdm

    from lerobot_chopsticks.reproduce.pipeline import pretrained_path
    from lerobot_chopsticks.sim.env import ChopsticksEnv

    torch.set_num_threads(1)
    policy_path = pretrained_path(args.run, args.agent, args.task)
    if not policy_path.is_dir():
        raise SystemExit(f"no trained agent at {policy_path}: run `lerobot-chopsticks reproduce` first")
    agent = Agent(args.task, policy_path)
    opened, demo_heights, open_states = demonstrations(args.run / "data" / args.task, args.episodes)
    response = opening_response(agent, open_states)
    env = ChopsticksEnv(args.task, placement=args.placement, episode_length=args.episode_length)
    episodes = [
        rollout(agent, env, index, opened)
        for index in tqdm(range(args.episodes), desc=f"{args.agent} on {args.task}", unit="episode")
    ]
    env.close()
    closed = [e for e in episodes if e["onset_step"] is not None]
    summary = {
        "agent": args.agent,
        "task": args.task,
        "placement": args.placement,
        "success_rate": 100.0 * float(np.mean([e["success"] for e in episodes])),
        "open_command_rad": round(opened, 4),
        "episodes_closing": len(closed),
        "episodes_closing_where_expert_would_not": sum(
            e["expert_phase_at_onset"] in ("approach", "descend") for e in closed
        ),
        "median_onset_height_mm": float(np.median([e["onset_height_mm"] for e in closed]))
        if closed
        else None,
        "demos_median_onset_height_mm": round(float(np.median(demo_heights)), 1),
        "demos_onset_height_range_mm": [round(min(demo_heights), 1), round(max(demo_heights), 1)],
        "open_states_probed": len(open_states),
        "commanded_opening_when_state_lowered_by": response,
    }
    if "knn_fraction" in episodes[0]:
        summary["episodes_switching_to_knn"] = sum(e["switches_to_knn"] > 0 for e in episodes)
        summary["median_knn_fraction"] = round(float(np.median([e["knn_fraction"] for e in episodes])), 3)
    suffix = "" if args.placement == "grid" else f"_{args.placement}"
    out = args.out or args.run / "diagnosis" / f"{args.agent}_{args.task}{suffix}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"summary": summary, "episodes": episodes}, indent=2))
    print(json.dumps(summary, indent=2))
    print(f"per-episode table in {out}")


if __name__ == "__main__":
    main()
