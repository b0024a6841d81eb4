"""Pushing a dataset with LeRobot's own ``push_to_hub`` and a dataset card for this robot."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from lerobot.datasets import LeRobotDataset

from lerobot_chopsticks.data.trajectory import EpisodeInfo
from lerobot_chopsticks.data.writer import read_episode_infos
from lerobot_chopsticks.layout import ACTION_NAMES, STATE_NAMES, UNITS

PAPER = (
    "L. Ke, J. Wang, T. Bhattacharjee, B. Boots, S. Srinivasa: Grasping with Chopsticks: Combating "
    "Covariate Shift in Model-free Imitation Learning for Fine Manipulation. ICRA 2021."
)
CITATION_BIBTEX = """@inproceedings{ke2021grasping,
  title     = {Grasping with Chopsticks: Combating Covariate Shift in Model-free Imitation Learning for Fine Manipulation},
  author    = {Ke, Liyiming and Wang, Jingqiang and Bhattacharjee, Tapomayukh and Boots, Byron and Srinivasa, Siddhartha},
  booktitle = {IEEE International Conference on Robotics and Automation (ICRA)},
  year      = {2021}
}"""
TAGS = ["chopsticks", "imitation-learning", "fine-manipulation", "mujoco", "lerobot-chopsticks"]


def _layout_table() -> str:
    rows = ["| index | observation.state | action | unit |", "|---|---|---|---|"]
    for j, name in enumerate(STATE_NAMES):
        action = ACTION_NAMES[j] if j < len(ACTION_NAMES) else "-"
        rows.append(f"| {j} | {name} | {action} | {UNITS[name]} |")
    return "\n".join(rows)


def dataset_description(tasks: list[str], infos: list[EpisodeInfo]) -> str:
    """Markdown for the card: robot, task, state/action layout with units, episode metadata."""
    sources = Counter(
        "scripted expert in MuJoCo" if i.source == "sim" else "converted raw files" for i in infos
    )
    return f"""\
Demonstrations of a 6-DOF arm with a pair of chopsticks as its end effector picking up a small
object and holding it in the air, as in Ke et al. (ICRA 2021). Made with the lerobot-chopsticks
plugin (`lerobot-chopsticks collect` / `convert`).

- **Task:** {"; ".join(tasks)}
- **Episodes:** {len(infos)} ({", ".join(f"{n} from {s}" for s, n in sources.items())}); 100 fps.
- **Objects:** {", ".join(sorted({i.object for i in infos}))} (cube: 10 mm edge; ball20 / ball14: 20 / 14 mm diameter).

### State and action

`observation.state` is the 11-D state and `action` the 8-D target end-effector pose (float32),
both in the robot base frame. Positions are the bottom (fixed) chopstick's tip and the object's
centre; the quaternion (w, x, y, z, unit norm, w >= 0) is the orientation of the chopsticks frame
(x along the bottom stick towards its tip, z normal to the plane in which the sticks open); the
opening is the hinge angle between the sticks (0 = tips together).
`observation.environment_state` (float32, 3) repeats the object position, indices 8-10 of the
state (the key LeRobot's ACT and Diffusion Policy read beside images).

{_layout_table()}

### Per-episode metadata

Extra columns of `meta/episodes/*/*.parquet`: `trajectory_id`, `object`, `placement`
(random / grid / unknown), `seed` (environment reset seed, -1 unknown), `success`,
`model_error_seed` (which simulated robot's kinematic model error, -1 unknown / real robot),
`source` (`sim` or the raw file). Select with e.g.
`LeRobotDataset(repo_id, episode_filter=lambda ep: ep["seed"] < 100)`.
"""


def card_kwargs(root: Path, tasks: list[str]) -> dict:
    """Keyword arguments for ``LeRobotDataset.push_to_hub`` that fill LeRobot's card template."""
    return {
        "tags": TAGS,
        "license": "apache-2.0",
        "dataset_description": dataset_description(tasks, read_episode_infos(root)),
        "paper": PAPER,
        "citation_bibtex": CITATION_BIBTEX,
    }


def push_dataset(root: Path, repo_id: str, private: bool = False) -> None:
    """Upload the dataset at ``root`` to ``repo_id`` (needs network and a Hub token)."""
    dataset = LeRobotDataset(repo_id, root=root)
    dataset.push_to_hub(private=private, **card_kwargs(root, list(dataset.meta.tasks.index)))
