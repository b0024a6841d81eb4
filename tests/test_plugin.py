"""The plugin as LeRobot sees it: discovery, the CLIs' parsing, and a cheap import.

Each check runs in a fresh interpreter, so that what it sees comes from LeRobot's plugin
discovery, not from modules this test session imported already.
"""

import json
import subprocess
import sys
import textwrap

import pytest

OUR_TYPES = {
    "PreTrainedConfig": {"noise_bc", "knn", "bc_knn_ensemble", "chopsticks_expert"},
    "EnvConfig": {"chopsticks"},
    "RobotConfig": {"chopsticks"},
    "TeleoperatorConfig": {"chopsticks_pose_stream", "chopsticks_keyboard", "chopsticks_gamepad"},
}


def run_python(code: str, cwd) -> dict:
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_discovery_registers_our_types(tmp_path):
    found = run_python(
        """
        import json
        from lerobot.configs import PreTrainedConfig
        from lerobot.envs import EnvConfig
        from lerobot.robots import RobotConfig
        from lerobot.teleoperators import TeleoperatorConfig
        from lerobot.utils.import_utils import register_third_party_plugins

        registries = [PreTrainedConfig, EnvConfig, RobotConfig, TeleoperatorConfig]
        before = {r.__name__: sorted(r.get_known_choices()) for r in registries}
        register_third_party_plugins()
        after = {
            r.__name__: {name: cls.__module__ for name, cls in r.get_known_choices().items()}
            for r in registries
        }
        print(json.dumps({"before": before, "after": after}))
        """,
        tmp_path,
    )
    for registry, names in OUR_TYPES.items():
        assert not names & set(found["before"][registry]), "registered before discovery ran"
        registered = found["after"][registry]
        assert names <= set(registered), (registry, sorted(registered))
        assert all(registered[n].startswith("lerobot_chopsticks.") for n in names)


PARSE_AND_STOP = """
    import json, sys
    from lerobot.scripts import {script} as script

    class Parsed(Exception):
        pass

    def stop(*args, **kwargs):
        raise Parsed(args, kwargs)

    setattr(script, "{stop_at}", stop)
    sys.argv = ["lerobot-cli", *{argv!r}]
    try:
        script.main()
    except Parsed as parsed:
        args, kwargs = parsed.args
    types = {{k: type(v).__module__ + "." + type(v).__name__ for k, v in {{**dict(enumerate(args)), **kwargs}}.items()}}
    print(json.dumps(types))
"""


@pytest.mark.slow  # a LeRobot CLI's start-up in a fresh interpreter
@pytest.mark.parametrize("discover", [False, True])
def test_lerobot_eval_parses_to_our_classes(tmp_path, discover):
    argv = ["--env.type=chopsticks", "--env.task=ball14", "--policy.type=chopsticks_expert"]
    if discover:
        argv.append("--policy.discover_packages_path=lerobot_chopsticks")
    # make_env is the first thing eval_main does with the parsed config.
    code = PARSE_AND_STOP.format(script="lerobot_eval", stop_at="make_env", argv=argv)
    env_cls = run_python(code, tmp_path)["0"]
    assert env_cls == "lerobot_chopsticks.envs.configuration_chopsticks.ChopsticksEnvConfig"
    code = PARSE_AND_STOP.format(script="lerobot_eval", stop_at="get_safe_torch_device", argv=argv)
    assert run_python(code, tmp_path)  # the policy config parsed (its device is asked first)


@pytest.mark.slow
def test_lerobot_eval_reports_a_bad_env_field_before_any_work(tmp_path):
    argv = ["--env.type=chopsticks", "--env.placement=bogus", "--policy.type=chopsticks_expert"]
    code = PARSE_AND_STOP.format(script="lerobot_eval", stop_at="make_env", argv=argv)
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode != 0  # not stopped at make_env: the parser refused the config
    errors = [line for line in result.stderr.splitlines() if "Error:" in line]
    assert errors[0] == "ValueError: env.placement must be one of random, grid; got 'bogus'", errors


@pytest.mark.slow
def test_lerobot_train_parses_our_policy(tmp_path):
    argv = [
        "--policy.type=noise_bc",
        "--policy.frame=object",
        "--dataset.repo_id=local/x",
        "--policy.push_to_hub=false",
    ]
    # make_train_eval_datasets(cfg) is the first use of the parsed training config.
    code = PARSE_AND_STOP.format(script="lerobot_train", stop_at="make_train_eval_datasets", argv=argv)
    code += "\n    print(json.dumps({'policy': type(args[0].policy).__module__}))"
    found = run_python(code, tmp_path)
    assert found["policy"] == "lerobot_chopsticks.policies.noise_bc.configuration_noise_bc"


def test_import_is_cheap(tmp_path):
    # Cheap by what it loads, not by a timing (issue #15: no timing assertions in tests; a time
    # limit fails on a loaded machine and passes on a slow import that happens to be fast there).
    found = run_python(
        """
        import json, os, sys
        import torch, lerobot.configs, lerobot.envs, lerobot.robots, lerobot.teleoperators, gymnasium  # needed anyway
        import lerobot_chopsticks
        heavy = ["mujoco", "pinocchio", "lerobot.datasets", "lerobot.policies.factory", "matplotlib", "scipy"]
        print(json.dumps({"loaded": [m for m in heavy if m in sys.modules], "files": os.listdir(".")}))
        """,
        tmp_path,
    )
    assert found["loaded"] == []  # no MuJoCo model, no kinematics, no dataset or policy machinery
    assert found["files"] == []  # nothing written


def test_registering_the_plugin_imports_no_mujoco_pinocchio_or_matplotlib(tmp_path):
    # LeRobot's register_third_party_plugins imports the repository root module in every
    # lerobot-train / lerobot-eval process and async-env worker; MuJoCo, Pinocchio and matplotlib
    # belong to the env and the tools, imported when they are used.
    heavy = ("mujoco", "pinocchio", "matplotlib")
    loaded = run_python(
        f"""
        import json, sys
        import lerobot_policy_chopsticks  # what LeRobot's plugin discovery imports
        print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in {heavy!r})))
        """,
        tmp_path,
    )
    assert loaded == []
