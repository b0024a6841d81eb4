"""lerobot-train's data loading on a chopsticks dataset against a bare in-memory loop (issue #15).

    .venv/bin/python benchmarks/bench_train_data.py --repo-id local/c --root data/cube --out outputs/bench_train_data.json

Measures, in one run on one machine:
- LeRobot's ``DataLoader`` batches of 256 from ``LeRobotDataset`` (shuffled, no workers), each
  frame read by ``__getitem__``, and, when the installed LeRobot has it (docs/lerobot_getitems.patch),
  the whole batch read by ``__getitems__``: seconds per batch, and whether both give the same batch;
- ``lerobot-train --config_path=configs/bc_objc_noise.json`` for ``--train-steps`` steps with each of
  ``--options`` (LeRobot's flags, without ``--``): steps/s from LeRobot's last log window, 1 / (updt_s + data_s),
  and from the wall clock of the whole run;
- the bare in-memory loop of the same model, loss and noise (benchmarks/bench_policies.py), the
  floor: each figure as a ratio to it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import torch

sys.path.insert(0, str(Path(__file__).parent))
from bench_policies import bare_loop_steps_per_s, lerobot_train, steady_steps_per_s

BATCH = 256


class _PerItem(torch.utils.data.Dataset):
    """The dataset without ``__getitems__``: the DataLoader reads one frame per call."""

    def __init__(self, dataset):
        self.dataset = dataset

    def __len__(self):
        return len(self.dataset)

    def __getitem__(self, idx):
        return self.dataset[idx]


def time_batches(dataset, batches: int) -> tuple[float, list]:
    """Seconds per shuffled batch of ``BATCH`` (no workers) and the first batch."""
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=BATCH, generator=torch.Generator().manual_seed(0), shuffle=True
    )
    it = iter(loader)
    first = next(it)
    start = time.perf_counter()
    for _ in range(batches):
        next(it)
    return (time.perf_counter() - start) / batches, first


def same_batch(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        a[k].dtype == b[k].dtype and torch.equal(a[k], b[k])
        if isinstance(a[k], torch.Tensor)
        else a[k] == b[k]
        for k in a
    )


def bench_fetch(repo_id: str, root: Path, batches: int) -> dict:
    from lerobot.datasets import LeRobotDataset

    dataset = LeRobotDataset(repo_id, root=root)
    per_item, first_item = time_batches(_PerItem(dataset), batches)
    found = {"frames": dataset.num_frames, "per_item_s_per_batch": per_item}
    print(f"DataLoader batch of {BATCH}, __getitem__ per frame: {per_item * 1e3:.1f} ms")
    if hasattr(dataset, "__getitems__"):
        batched, first_batched = time_batches(dataset, batches)
        found |= {
            "getitems_s_per_batch": batched,
            "getitems_same_batch": same_batch(first_item, first_batched),
        }
        print(
            f"DataLoader batch of {BATCH}, __getitems__: {batched * 1e3:.1f} ms "
            f"({per_item / batched:.1f}x; same batch: {found['getitems_same_batch']})"
        )
    return found


def lerobot_train_with(repo_id: str, root: Path, steps: int, option: str, out: Path) -> dict:
    """One lerobot-train run of configs/bc_objc_noise.json with the flag ``--<option>``."""
    dataset = SimpleNamespace(repo_id=repo_id, root=root)
    try:
        wall, log = lerobot_train(
            dataset, steps, None, out, batch_size=None, log_freq=max(1, steps // 3), extra=(f"--{option}",)
        )
    except subprocess.CalledProcessError as e:
        return {"option": option, "error": e.stderr.strip().splitlines()[-1]}
    steady, update, data = steady_steps_per_s(log)
    return {
        "option": option,
        "steady_steps_per_s": steady,
        "update_s": update,
        "data_s": data,
        "wall_s": wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--root", type=Path, required=True)
    parser.add_argument("--batches", type=int, default=20, help="DataLoader batches timed")
    parser.add_argument("--train-steps", type=int, default=300)
    parser.add_argument(
        "--options",
        nargs="*",
        default=["num_workers=0", "num_workers=1", "num_workers=2", "dataset.streaming=true"],
        help="lerobot-train flags without their leading --, one measurement each",
    )
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_train_data.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)  # as the bare loop in bench_policies and the configs' single process

    import lerobot

    found = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load": os.getloadavg()},
        "lerobot": str(Path(lerobot.__file__).parent),
        "fetch": bench_fetch(args.repo_id, args.root, args.batches),
    }
    from lerobot.datasets import LeRobotDataset

    bare = bare_loop_steps_per_s(LeRobotDataset(args.repo_id, root=args.root), 500)
    found["bare_loop_steps_per_s"] = bare
    print(f"bare in-memory loop (floor): {bare:.0f} steps/s")
    found["train"] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, option in enumerate(args.options):
            row = lerobot_train_with(args.repo_id, args.root, args.train_steps, option, Path(tmp) / str(i))
            found["train"].append(row)
            if "error" in row:
                print(f"lerobot-train {option}: failed: {row['error']}")
                continue
            print(
                f"lerobot-train {option}: {row['steady_steps_per_s']:.1f} steps/s "
                f"({row['steady_steps_per_s'] / bare:.3f} of bare) = 1 / (updt {row['update_s'] * 1e3:.1f} ms "
                f"+ data {row['data_s'] * 1e3:.1f} ms); {args.train_steps} steps in {row['wall_s']:.0f} s"
            )
    found["machine"]["load_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(found, indent=2))


if __name__ == "__main__":
    main()
