"""A recording session on the digital twin, through LeRobot's own CLIs (issue 30's closing measurement).

The servo chain (``tests/twin/dynamixel.py``: Dynamixel Protocol 2.0 on a pty, MuJoCo moving the
joints) and the tracker (``tests/twin/natnet_server.py``: NatNet frames on loopback, the object's
rigid body fed from the twin's physics) stand in for the hardware; everything from
``--robot.type=chopsticks_follower`` down to the bytes on the wire is the real code:

1. ``lerobot-calibrate`` (the operator's "zero pose" answered by moving the limp twin by hand);
2. ``lerobot-rollout --strategy.type=episodic`` with the scripted expert as the policy, recording
   ``--episodes`` episodes into a LeRobotDataset;
3. ``lerobot-replay`` of the first episode.

Reports per episode whether the twin's own success check fired (the object held 1 s in the air),
the recorded frames against the 100 Hz the loop is paced at, and the wire traffic per control tick.

    MUJOCO_GL=egl .venv/bin/python benchmarks/bench_twin_record.py [--task cube] [--seed 0] [--policy DIR] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from twin.session import session


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="cube")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--episode-time-s", type=float, default=12.0)
    parser.add_argument(
        "--policy", type=Path, help="a pretrained_model folder (default: the scripted expert)"
    )
    parser.add_argument(
        "--believed-model",
        action="store_true",
        help="the robot's state by the simulation's believed kinematics (what simulated demonstrations saw)",
    )
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        found = session(
            args.task,
            args.seed,
            args.episodes,
            args.episode_time_s,
            Path(work),
            args.policy,
            args.believed_model,
        )
    print(json.dumps(found, indent=2))
    if args.out:
        args.out.write_text(json.dumps(found, indent=2) + "\n")


if __name__ == "__main__":
    main()
