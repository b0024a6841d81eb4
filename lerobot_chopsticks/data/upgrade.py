"""``lerobot-chopsticks upgrade --root=ROOT``: add ``observation.environment_state`` to a dataset that
lacks it, in place: one written before the key existed, or recorded with ``lerobot-record``
(which folds every float of the robot into ``observation.state``).

The new column is the object part of ``observation.state`` (``layout.OBJECT``). LeRobot's
``add_features`` rewrites the data but drops the new key's statistics; every statistic is per
dimension, so the object slice of the state's statistics (dataset and per episode) is exactly
what LeRobot computes for the new column. Built beside ``root`` and swapped in at the end, holding
the root's write lock (lock.py), as ``collect`` and ``convert`` do.
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

STATS_PREFIX = "stats/"


@dataclass
class UpgradeConfig:
    """Add observation.environment_state to a LeRobotDataset, in place."""

    # the LeRobotDataset directory to upgrade in place
    root: Path


def _object_slice(stats: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The state's statistics restricted to the object dimensions ("count" stays as it is)."""
    from lerobot_chopsticks.layout import OBJECT

    return {name: value if name == "count" else np.asarray(value)[OBJECT] for name, value in stats.items()}


def _add_episode_stats(root: Path) -> None:
    """Per-episode statistics of the new key, as columns of ``meta/episodes``, from the state's."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

    from lerobot_chopsticks.data.writer import EPISODES_DIR
    from lerobot_chopsticks.layout import OBJECT

    for path in sorted((root / EPISODES_DIR).glob("*/*.parquet")):
        table = pq.read_table(path)
        for column in [c for c in table.column_names if c.startswith(f"{STATS_PREFIX}{OBS_STATE}/")]:
            stat = column.rsplit("/", 1)[1]
            values = table.column(column).to_pylist()
            sliced = values if stat == "count" else [v[OBJECT] for v in values]
            table = table.append_column(
                f"{STATS_PREFIX}{OBS_ENV_STATE}/{stat}", pa.array(sliced, table.schema.field(column).type)
            )
        pq.write_table(table, path)


def add_environment_state(root: Path) -> bool:
    """Add ``observation.environment_state`` to the dataset at ``root``; False if it has it already.

    Raises ValueError if the dataset's ``observation.state`` is not the 11-D state of layout.py.
    """
    import pandas as pd
    from lerobot.datasets import LeRobotDataset
    from lerobot.datasets.dataset_tools import add_features
    from lerobot.datasets.io_utils import write_stats
    from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

    from lerobot_chopsticks.data.features import environment_state_feature
    from lerobot_chopsticks.data.writer import make_staging, move_into_place
    from lerobot_chopsticks.layout import OBJECT, STATE_NAMES

    root = Path(root).resolve()
    source = LeRobotDataset(f"local/{root.name}", root=root)
    if OBS_ENV_STATE in source.meta.features:
        return False
    names = source.meta.features.get(OBS_STATE, {}).get("names")
    if list(names or []) != list(STATE_NAMES):
        raise ValueError(
            f"{root}: {OBS_STATE} is named {names}, not the chopsticks state {list(STATE_NAMES)}"
        )
    # The order in which add_features reads the data files.
    files = sorted((root / "data").glob("*/*.parquet"))
    states = np.concatenate([np.stack(pd.read_parquet(f, columns=[OBS_STATE])[OBS_STATE]) for f in files])
    staging = make_staging(root)
    work = staging / "dataset"
    try:
        upgraded = add_features(
            source,
            {OBS_ENV_STATE: (states[:, OBJECT].astype(np.float32), environment_state_feature())},
            output_dir=work,
            repo_id=source.repo_id,
        )
        write_stats({**upgraded.meta.stats, OBS_ENV_STATE: _object_slice(source.meta.stats[OBS_STATE])}, work)
        _add_episode_stats(work)
        move_into_place(work, root, staging)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return True


def run(cfg: UpgradeConfig) -> int:
    from lerobot.utils.constants import OBS_ENV_STATE

    from lerobot_chopsticks.data.lock import DatasetBusyError, dataset_lock
    from lerobot_chopsticks.data.options import output_error
    from lerobot_chopsticks.data.writer import is_dataset

    if not is_dataset(cfg.root):
        print(f"{cfg.root}: no LeRobotDataset (meta/info.json missing)", file=sys.stderr)
        return 2
    try:
        with dataset_lock(cfg.root):
            added = add_environment_state(cfg.root)
    except (ValueError, DatasetBusyError) as err:
        print(str(err), file=sys.stderr)
        return 1
    except OSError as err:
        print(output_error(cfg.root, err), file=sys.stderr)
        return 1
    print(f"{cfg.root}: {'added' if added else 'already has'} {OBS_ENV_STATE}")
    return 0
