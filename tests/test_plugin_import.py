"""Registering the plugin stays cheap: the module LeRobot imports loads no simulator or plotting.

LeRobot's ``register_third_party_plugins`` imports ``lerobot_policy_chopsticks`` (the repository
root module) in every lerobot-train / lerobot-eval process and every async-env worker; MuJoCo,
Pinocchio and matplotlib belong to the env and the tools, imported when they are used.
"""

import json
import subprocess
import sys
import textwrap

HEAVY = ("mujoco", "pinocchio", "matplotlib")


def test_registering_the_plugin_imports_no_mujoco_pinocchio_or_matplotlib(tmp_path):
    code = f"""
        import json, sys
        import lerobot_policy_chopsticks  # what LeRobot's plugin discovery imports
        print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in {HEAVY!r})))
    """
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []
