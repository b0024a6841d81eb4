"""The tasks of the Fig. 5 experiment: the paper's (CS285 experts and data) and our analytic ones.

gymnasium versions whose observations match the CS285 data: Hopper, HalfCheetah and Walker2d
v5 have v2's layout; Ant-v4 with contact forces and Humanoid-v4 have v2's sizes (111, 376).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_chopsticks.noise_gym.cs285 import ExpertPolicy
from lerobot_chopsticks.noise_gym.experts import EXPERTS, Expert

# task -> (CS285 name, env kwargs, has an expert_data file)
_CS285 = {
    "Ant-v4": ("Ant", {"use_contact_forces": True}, True),
    "HalfCheetah-v5": ("HalfCheetah", {}, True),
    "Hopper-v5": ("Hopper", {}, True),
    "Walker2d-v5": ("Walker2d", {}, True),
    "Humanoid-v4": ("Humanoid", {}, False),  # the public homework has no Humanoid data
}
PAPER_TASKS = tuple(_CS285)
ANALYTIC_TASKS = tuple(EXPERTS)


@dataclass(frozen=True)
class Task:
    env_id: str
    make_expert: Callable[[], Expert]
    env_kwargs: Mapping = field(default_factory=dict)
    data: Path | None = None  # the given demonstrations (expert_data_*.npz), if any


def get_task(name: str, reference_dir: Path) -> Task:
    """The task ``name``; CS285 files are looked up in ``reference_dir``. Raises for unknown names."""
    if name in _CS285:
        env, kwargs, has_data = _CS285[name]
        policy = Path(reference_dir) / f"expert_policy_{env}.npz"
        data = Path(reference_dir) / f"expert_data_{env}-v2.npz" if has_data else None
        for path in (policy, data):
            if path is not None and not path.is_file():
                raise FileNotFoundError(
                    f"{path}: no such file; {name} needs the CS285 homework's expert_policy_{env}.npz"
                    f"{f' and expert_data_{env}-v2.npz' if has_data else ''} in the reference folder"
                )
        return Task(name, lambda: ExpertPolicy(policy), kwargs, data)
    if name in EXPERTS:
        return Task(name, EXPERTS[name])
    raise ValueError(f"no expert for {name!r}; known tasks: {sorted(PAPER_TASKS + ANALYTIC_TASKS)}")
