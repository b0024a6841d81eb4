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
    "RobotConfig": {"chopsticks", "chopsticks_follower"},
    "TeleoperatorConfig": {
        "chopsticks_pose_stream",
        "chopsticks_keyboard",
        "chopsticks_gamepad",
        "chopsticks_natnet",
    },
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
    from lerobot.scripts import lerobot_eval, lerobot_train

    class Parsed(Exception):
        pass

    def stop(*args, **kwargs):
        raise Parsed(args, kwargs)

    def parse(script, stop_at, argv):
        # The types of what the CLI's main passes to stop_at (its first use of the parsed config).
        script = {{"lerobot_eval": lerobot_eval, "lerobot_train": lerobot_train}}[script]
        original = getattr(script, stop_at)
        setattr(script, stop_at, stop)
        sys.argv = ["lerobot-cli", *argv]
        try:
            script.main()
        except Parsed as parsed:
            args, kwargs = parsed.args
        except Exception as error:  # refused before any work: the chain of errors, as a traceback shows it
            chain = []
            while error is not None:
                chain.insert(0, f"{{type(error).__name__}}: {{error}}")
                error = error.__cause__ or error.__context__
            return {{"errors": chain}}
        finally:
            setattr(script, stop_at, original)
        types = {{k: type(v).__module__ + "." + type(v).__name__ for k, v in {{**dict(enumerate(args)), **kwargs}}.items()}}
        if hasattr(args[0], "policy"):  # a training config: its policy's config class
            types["policy"] = type(args[0].policy).__module__
        return types

    print(json.dumps([parse(*run) for run in {runs!r}]))
"""


def parse_in_one_interpreter(runs: list[tuple[str, str, list[str]]], cwd) -> list[dict]:
    """``(script, stop_at, argv)`` parsed one after another in one fresh interpreter (a LeRobot
    CLI's start-up is most of such a check): the types each run's main passed to ``stop_at``."""
    return run_python(PARSE_AND_STOP.format(runs=runs), cwd)


EVAL_ARGV = ["--env.type=chopsticks", "--env.task=ball14", "--policy.type=chopsticks_expert"]


@pytest.mark.slow  # LeRobot CLIs' start-up in a fresh interpreter
def test_lerobot_eval_and_train_parse_to_our_classes(tmp_path):
    train_argv = [
        "--policy.type=noise_bc",
        "--policy.frame=object",
        "--dataset.repo_id=local/x",
        "--policy.push_to_hub=false",
    ]
    # make_env is the first thing eval_main does with the parsed config, after asking for the
    # policy's device; make_train_eval_datasets(cfg) the first use of the training config.
    device, env, train = parse_in_one_interpreter(
        [
            ("lerobot_eval", "get_safe_torch_device", EVAL_ARGV),
            ("lerobot_eval", "make_env", EVAL_ARGV),
            ("lerobot_train", "make_train_eval_datasets", train_argv),
        ],
        tmp_path,
    )
    assert device  # the policy config parsed (its device is asked first)
    assert env["0"] == "lerobot_chopsticks.envs.configuration_chopsticks.ChopsticksEnvConfig"
    assert train["policy"] == "lerobot_chopsticks.policies.noise_bc.configuration_noise_bc"


@pytest.mark.slow
def test_lerobot_eval_with_the_discover_packages_path_parses_our_env_and_refuses_a_bad_field(tmp_path):
    argv = [*EVAL_ARGV, "--policy.discover_packages_path=lerobot_chopsticks"]
    bad = ["--env.type=chopsticks", "--env.placement=bogus", "--policy.type=chopsticks_expert"]
    env, refused = parse_in_one_interpreter(
        [("lerobot_eval", "make_env", argv), ("lerobot_eval", "make_env", bad)], tmp_path
    )
    assert env["0"] == "lerobot_chopsticks.envs.configuration_chopsticks.ChopsticksEnvConfig"
    # Not stopped at make_env: the parser refused the config.
    assert refused["errors"][0] == "ValueError: env.placement must be one of random, grid; got 'bogus'", (
        refused
    )


def test_registering_the_plugin_is_cheap(tmp_path):
    # LeRobot's register_third_party_plugins imports the repository root module in every
    # lerobot-train / lerobot-eval process and async-env worker: it registers every type but loads
    # no MuJoCo model, kinematics, dataset or policy machinery, nor matplotlib (they belong to the
    # env and the tools, imported when used), and writes nothing. Cheap by what it loads, not by a
    # timing (issue #15: a time limit fails on a loaded machine).
    found = run_python(
        """
        import json, os, sys
        import torch, lerobot.configs, lerobot.envs, lerobot.robots, lerobot.teleoperators, gymnasium  # needed anyway
        import lerobot_policy_chopsticks  # what LeRobot's plugin discovery imports
        heavy = ["mujoco", "pinocchio", "lerobot.datasets", "lerobot.policies.factory", "matplotlib", "scipy"]
        print(json.dumps({
            "chopsticks": "lerobot_chopsticks" in sys.modules,
            "loaded": [m for m in sys.modules if any(m == h or m.startswith(h + ".") for h in heavy)],
            "files": os.listdir("."),
        }))
        """,
        tmp_path,
    )
    assert found == {"chopsticks": True, "loaded": [], "files": []}
