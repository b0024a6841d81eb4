"""A session on the twin: the servo chain, a NatNet server tracking its object, the expert as a
policy; what ``benchmarks/bench_twin_record.py`` and ``tests/test_twin_record.py`` share."""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from unittest import mock

from lerobot_chopsticks.layout import ARM_JOINTS, FPS, OPENING_JOINT
from twin.dynamixel import DynamixelTwin
from twin.natnet_server import NatNetServer, _free_udp_port

JOINTS = (*ARM_JOINTS, OPENING_JOINT)
OBJECT_BODY = "object"
IDENTITY = (1.0, 0.0, 0.0, 0.0)


@contextmanager
def tracked_twin(task: str, seed: int):
    """The twin and a NatNet server whose 'object' body follows the twin's object at 100 Hz."""
    port = _free_udp_port()
    with DynamixelTwin(task=task, seed=seed) as twin, NatNetServer([OBJECT_BODY], data_port=port) as tracker:
        stop, successes = threading.Event(), []  # the sim times at which the success check fired

        def feed() -> None:
            while not stop.is_set():
                tracker.set_pose(OBJECT_BODY, twin.object_pos, IDENTITY)
                if twin.is_success and not successes:
                    successes.append(twin.sim_time)
                time.sleep(1 / FPS)

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        try:
            yield twin, tracker, successes
        finally:
            stop.set()
            feeder.join()


def robot_args(twin, tracker, calibration_dir: Path) -> list[str]:
    return [
        "--robot.type=chopsticks_follower",
        f"--robot.port={twin.port}",
        "--robot.id=twin",
        f"--robot.calibration_dir={calibration_dir}",
        "--robot.tracking.transmission=unicast",
        f"--robot.tracking.command_port={tracker.command_port}",
        f"--robot.tracking.data_port={tracker.data_port}",
        # The stand-in, the twin and LeRobot's loop share one process (and a loaded machine's CPU),
        # so frames may come late; Motive's would not (the default 0.1 s is 12 of its frames).
        "--robot.tracking.stale_after_s=0.5",
        f"--robot.object_body={OBJECT_BODY}",
    ]


def run_cli(module, args: list[str]) -> None:
    with mock.patch.object(sys, "argv", [module.__name__, *args]):
        module.main()


def calibrate(twin, args: list[str]) -> None:
    """lerobot-calibrate with the operator's answer: the limp arm put in the zero pose by hand."""
    from lerobot.scripts import lerobot_calibrate

    def operator(prompt: str = "") -> str:
        twin.move_by_hand(dict.fromkeys(JOINTS, 0.0))
        return "c"

    with mock.patch("builtins.input", operator):
        run_cli(lerobot_calibrate, args)
    home = dict(zip(JOINTS, [*twin.env._home_q, twin.env._home_opening], strict=True))
    twin.move_by_hand(home)  # back to where the episode starts (the torque is off after calibrating)


def expert_policy(task: str, out: Path) -> Path:
    from lerobot.policies import make_pre_post_processors

    from lerobot_chopsticks.policies.chopsticks_expert.configuration_chopsticks_expert import (
        ChopsticksExpertConfig,
    )
    from lerobot_chopsticks.policies.chopsticks_expert.modeling_chopsticks_expert import (
        ChopsticksExpertPolicy,
    )

    config = ChopsticksExpertConfig(task=task, device="cpu")
    ChopsticksExpertPolicy(config).save_pretrained(out)
    for processor in make_pre_post_processors(config):
        processor.save_pretrained(out)
    return out


def believed_kinematics():
    """The robot's kinematics as the simulation's controller believes them (``model_error`` of the
    env defaults): the model the states of simulated demonstrations were computed with, while the
    twin's arm is the MJCF itself."""
    from functools import partial

    from lerobot_chopsticks.env_settings import DEFAULTS
    from lerobot_chopsticks.sim.kinematics import Kinematics

    return mock.patch(
        "lerobot_chopsticks.sim.kinematics.Kinematics",
        partial(Kinematics, DEFAULTS.model_error, DEFAULTS.model_error_seed),
    )


def record(
    args: list[str], policy: Path, root: Path, task: str, episodes: int, episode_time_s: float
) -> None:
    """lerobot-rollout's episodic strategy (what records in LeRobot 0.6) with ``policy`` on the robot."""
    from lerobot.scripts import lerobot_rollout

    run_cli(
        lerobot_rollout,
        [
            *args,
            "--strategy.type=episodic",
            f"--policy.path={policy}",
            f"--fps={FPS}",
            f"--dataset.repo_id=local/rollout_chopsticks_twin_{task}",
            f"--dataset.root={root}",
            f"--dataset.fps={FPS}",
            f"--dataset.num_episodes={episodes}",
            f"--dataset.episode_time_s={episode_time_s}",
            "--dataset.reset_time_s=0",
            "--dataset.push_to_hub=false",
            "--dataset.video=false",
            f"--dataset.single_task=pick up the {task}",
            "--return_to_initial_position=false",
            "--play_sounds=false",
        ],
    )


def session(
    task: str,
    seed: int,
    episodes: int,
    episode_time_s: float,
    work: Path,
    policy: Path | None = None,
    believed_model: bool = False,
) -> dict:
    """Calibrate, record ``episodes`` with ``policy`` (a ``pretrained_model`` folder; None: the
    scripted expert), replay the first; the numbers of the session. ``believed_model``: the robot
    computes its state with :func:`believed_kinematics` instead of its MJCF's."""
    from lerobot.datasets import LeRobotDataset
    from lerobot.scripts import lerobot_replay

    policy = policy or expert_policy(task, work / "expert")
    root = work / "dataset"
    with tracked_twin(task, seed) as (twin, tracker, successes):
        args = robot_args(twin, tracker, work / "calibration")
        calibrate(twin, args)
        twin.reset_traffic()
        start = time.perf_counter()
        with believed_kinematics() if believed_model else contextlib.nullcontext():
            record(args, policy, root, task, episodes, episode_time_s)
        seconds = time.perf_counter() - start
        traffic = twin.traffic()
        dataset = LeRobotDataset(f"local/rollout_chopsticks_twin_{task}", root=root)
        frames = dataset.num_frames
        run_cli(
            lerobot_replay,
            [
                *args,
                f"--dataset.repo_id=local/rollout_chopsticks_twin_{task}",
                f"--dataset.root={root}",
                "--dataset.episode=0",
                "--play_sounds=false",
            ],
        )
        return {
            "task": task,
            "policy": str(policy),
            "believed_model": believed_model,
            "episodes_recorded": dataset.num_episodes,
            "twin_success": bool(successes),
            "success_at_sim_s": round(successes[0], 2) if successes else None,
            "frames": frames,
            "episode_time_s": episode_time_s,
            "recorded_rate_hz": round(frames / (episodes * episode_time_s), 1),
            "session_s": round(seconds, 1),
            "wire_per_tick": {
                "host_bytes": round(traffic.host_bytes / frames, 1),
                "host_packets": round(traffic.host_packets / frames, 2),
                "servo_bytes": round(traffic.servo_bytes / frames, 1),
                "servo_packets": round(traffic.servo_packets / frames, 2),
            },
            "physics_max_lag_s": round(twin.max_lag, 4),
        }
