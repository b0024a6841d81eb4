"""``lerobot-chopsticks``: draccus configs with LeRobot-shaped flags, their help and their errors."""

from __future__ import annotations

import dataclasses
import importlib
import typing

import pytest

from lerobot_chopsticks.cli import COMMANDS, main, parse_config
from lerobot_chopsticks.data.collect import CollectConfig
from lerobot_chopsticks.envs import ChopsticksEnvConfig

DATASET = ["--dataset.root=ds", "--dataset.repo_id=local/ds"]
# LeRobot's own EnvConfig fields, without a comment there: draccus shows no default for them.
UNDOCUMENTED = {"max_parallel_tasks", "disable_env_checker"}


def config_class(command: str) -> type:
    module_name, class_name, _ = COMMANDS[command]
    return getattr(importlib.import_module(module_name), class_name)


def flags(cls: type, prefix: str = "") -> dict[str, object]:
    """``--flag`` -> the field's default (``dataclasses.MISSING`` if required), nested configs
    flattened as draccus names them."""
    found = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(hints[f.name]):
            found |= flags(hints[f.name], f"{name}.")
        elif f.default_factory is not dataclasses.MISSING:
            found[name] = f.default_factory()
        else:
            found[name] = f.default
    return found


def test_train_takes_lerobot_trains_flags(capsys, monkeypatch):
    """``train`` is LeRobot-parsed: its help is lerobot-train's, under its own name."""
    import sys

    monkeypatch.setattr(sys, "argv", sys.argv[:1])
    text = help_text("train", capsys)
    assert text.startswith("usage: lerobot-chopsticks train ")
    assert all(
        f"--{flag} " in text for flag in ("config_path", "dataset.repo_id", "steps", "seed", "policy.type")
    )


def help_text(command: str, capsys) -> str:
    with pytest.raises(SystemExit) as stopped:
        main([command, "--help"])
    assert stopped.value.code == 0
    return " ".join(capsys.readouterr().out.split())  # argparse wraps lines


@pytest.mark.parametrize("command", sorted(c for c, (_, config, _) in COMMANDS.items() if config is not None))
def test_help_lists_every_field_with_its_default(command, capsys):
    text = help_text(command, capsys)
    assert text.startswith(f"usage: lerobot-chopsticks {command} ")
    for flag, default in flags(config_class(command)).items():
        entry = text.split(f"--{flag} ")
        assert len(entry) >= 3, f"--{flag} missing from the usage or the options"  # usage, entry
        if default is not dataclasses.MISSING and flag.rsplit(".", 1)[-1] not in UNDOCUMENTED:
            # argparse may break a long default anywhere: compare without spaces
            shown = entry[-1].split(" --")[0].replace(" ", "")
            assert f"(default:{default})".replace(" ", "") in shown, (flag, entry[-1][:200])


def test_collect_help_shows_its_own_placement_default_and_the_env_fields(capsys):
    text = help_text("collect", capsys)
    assert "--env.placement str random on the plate, or grid: cell seed mod 25 (default: random)" in text
    assert "--env.episode_length int steps before a timeout (100 Hz) (default: 1500)" in text
    assert "--dataset.repo_id str USER/NAME on the Hugging Face Hub (required)" in text


def test_collect_places_at_random_unless_told_and_the_env_config_keeps_the_grid():
    parse = lambda *argv: parse_config(CollectConfig, [*DATASET, "--env.task=cube", *argv], "collect")  # noqa: E731
    assert parse().env.placement == "random"
    assert parse("--env.model_error=0").env.placement == "random"  # a nested flag keeps the others
    assert parse("--env.placement=grid").env.placement == "grid"
    assert ChopsticksEnvConfig().placement == "grid"
    cfg = parse("--dart_noise=[0.002,0.01]", "--dataset.append=true", "--progress=false")
    assert cfg.dart_noise == (0.002, 0.01) and cfg.dataset.mode == "append" and not cfg.progress


@pytest.mark.parametrize(
    "argv, message",
    [
        (["collect", *DATASET], "env.task must be one of cube, ball20, ball14; got None"),
        (
            ["collect", *DATASET, "--env.task=bowl"],
            "env.task must be one of cube, ball20, ball14; got 'bowl'",
        ),
        (["collect", *DATASET, "--env.task=cube", "--episodes=many"], "`episodes`: Couldn't parse 'many'"),
        (["collect", "--env.task=cube", "--dataset.root=ds"], "Missing required field(s) `repo_id`"),
        (
            ["collect", *DATASET, "--env.task=cube", "--dart_noise=[0.002,-1]"],
            "dart_noise: each std must be finite and >= 0, got [0.002, -1.0]",
        ),
        (
            ["convert", "--src=raw", *DATASET, "--dataset.append=true", "--dataset.overwrite=true"],
            "dataset.overwrite and dataset.append exclude each other",
        ),
        (["convert", *DATASET], "Missing required field(s) `src`"),
        (["reproduce", "--scale=huge"], "scale must be one of full, quick, tiny; got 'huge'"),
        (["reproduce", "--out=x"], "unrecognized arguments: --out=x"),
        (
            ["reproduce", "--noise_gym_reference=/nonexistent/cs285"],
            "noise_gym_reference: no folder /nonexistent/cs285 (stage 5 reads the CS285 experts there): "
            "give --noise_gym_reference=PATH or --skip_noise_gym=true",
        ),
    ],
)
def test_a_bad_value_is_one_line_naming_the_field(argv, message, capsys):
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert err.splitlines()[-1].startswith(f"lerobot-chopsticks {argv[0]}: error: ")


def test_an_unknown_command_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["colect"])
    assert stopped.value.code == 2
    assert "invalid choice: 'colect'" in capsys.readouterr().err
