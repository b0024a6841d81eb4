"""``lerobot-chopsticks``: the project's own commands beside LeRobot's CLIs.

Each subcommand lives in a module exposing a dataclass config and ``run(cfg) -> int``; the
config is parsed by draccus, as LeRobot's CLIs parse theirs, so the flags are LeRobot's
(``--env.task=cube``, ``--dataset.root=DIR``, ``--config_path=FILE``) and ``--help`` lists every
field with its default. Modules are imported only when their command runs, so the top-level
``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name: (module, its config class, help); a command without a config class is LeRobot-parsed: its
# module's ``main()`` reads ``sys.argv`` with LeRobot's own parser (the flags of a LeRobot CLI).
COMMANDS: dict[str, tuple[str, str | None, str]] = {
    "collect": (
        "lerobot_chopsticks.data.collect",
        "CollectConfig",
        "collect scripted-expert demonstrations as a LeRobotDataset",
    ),
    "convert": (
        "lerobot_chopsticks.data.convert",
        "ConvertConfig",
        "convert raw demonstrations (.npz/.csv) to a LeRobotDataset",
    ),
    "upgrade": (
        "lerobot_chopsticks.data.upgrade",
        "UpgradeConfig",
        "add observation.environment_state to an older or lerobot-record dataset",
    ),
    "reproduce": (
        "lerobot_chopsticks.reproduce.pipeline",
        "ReproduceConfig",
        "reproduce the paper's Table I and figures",
    ),
    "dagger": (
        "lerobot_chopsticks.reproduce.dagger",
        "DaggerConfig",
        "DAgger: train, roll out, relabel with the expert, aggregate, retrain",
    ),
    "train": (
        "lerobot_chopsticks.training.train",
        None,
        "lerobot-train's training with the frames in memory (same flags, same weights, faster)",
    ),
    "info": ("lerobot_chopsticks.info", "InfoConfig", "print the types this plugin registers with LeRobot"),
}


def parse_config(config_class: type, argv: list[str], prog: str):
    """``argv`` as an instance of ``config_class``; a user's mistake exits (2) with one line naming
    the field. LeRobot's ``parser.wrap`` parses ``sys.argv`` only and shows a check in a config's
    ``__post_init__`` as a traceback; its help and draccus's parser are used as they are."""
    import draccus
    from draccus.utils import DecodingError, ParsingError
    from lerobot.configs.parser import print_scoped_help

    if "--help" in argv or "-h" in argv:
        # LeRobot's help (draccus's own lists each nested config's --<name> twice), which takes
        # the program's name from argv[0].
        program, sys.argv[0] = sys.argv[0], prog
        try:
            print_scoped_help(config_class, argv)
        finally:
            sys.argv[0] = program
        sys.exit(0)
    try:
        return draccus.parse(config_class=config_class, args=argv, prog=prog)
    except ParsingError as err:
        # A DecodingError names the field; otherwise a __post_init__ raised, its message names it.
        cause = err
        while not isinstance(cause, DecodingError) and cause.__cause__ is not None:
            cause = cause.__cause__
        print(f"{prog}: error: {' '.join(str(cause).split())}", file=sys.stderr)
        sys.exit(2)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in COMMANDS:
        parser = argparse.ArgumentParser(prog="lerobot-chopsticks", description=__doc__.splitlines()[0])
        sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
        for name, (_, _, help_text) in COMMANDS.items():
            sub.add_parser(name, help=help_text)
        parser.parse_args(argv[:1])  # prints the help, or the error, and exits
    name, module_name, class_name = argv[0], *COMMANDS[argv[0]][:2]
    try:  # a Ctrl-C while LeRobot and torch are imported (seconds) is one line too
        module = importlib.import_module(module_name)
        if class_name is None:
            sys.argv = [f"lerobot-chopsticks {name}", *argv[1:]]
            return int(module.main() or 0)
        cfg = parse_config(getattr(module, class_name), argv[1:], f"lerobot-chopsticks {name}")
        return int(module.run(cfg) or 0)
    except KeyboardInterrupt:  # a command that writes says what it kept; this is for the others
        print(f"lerobot-chopsticks {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
