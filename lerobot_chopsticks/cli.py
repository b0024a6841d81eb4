"""``lerobot-chopsticks``: the project's own commands beside LeRobot's CLIs.

Each subcommand lives in a module exposing ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported only when their command runs, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS: dict[str, tuple[str, str]] = {
    "collect": (
        "lerobot_chopsticks.data.collect",
        "collect scripted-expert demonstrations as a LeRobotDataset",
    ),
    "convert": (
        "lerobot_chopsticks.data.convert",
        "convert raw demonstrations (.npz/.csv) to a LeRobotDataset",
    ),
    "upgrade": (
        "lerobot_chopsticks.data.upgrade",
        "add observation.environment_state to an older or lerobot-record dataset",
    ),
    "reproduce": ("lerobot_chopsticks.reproduce.pipeline", "reproduce the paper's Table I and figures"),
    "dagger": (
        "lerobot_chopsticks.reproduce.dagger",
        "DAgger: train, roll out, relabel with the expert, aggregate, retrain",
    ),
    "info": ("lerobot_chopsticks.info", "print the types this plugin registers with LeRobot"),
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="lerobot-chopsticks", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # Build only the chosen command's parser: importing every module would make --help slow.
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, (module_name, help_text) in COMMANDS.items():
        cmd = sub.add_parser(name, help=help_text)
        if name == chosen:
            module = importlib.import_module(module_name)
            module.add_arguments(cmd)
            cmd.set_defaults(_run=module.run)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:  # a command that writes says what it kept; this is for the others
        print(f"lerobot-chopsticks {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
