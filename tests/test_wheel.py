"""A wheel install ships what the commands need: the Table I configs (``reproduce``'s and
``dagger``'s defaults) and the MJCF, found by ``importlib.resources`` outside the checkout.

Builds the wheel with ``uv build`` from a copy of the tracked files, installs it with no
dependencies into a throwaway ``uv venv``, and runs that venv's Python from a temporary
directory with this environment's site-packages on PYTHONPATH for the dependencies (an
editable install's finder there is not run from PYTHONPATH, so only the wheel's
``lerobot_chopsticks`` is importable). Skipped without ``uv`` (on PATH, ``$UV`` or
``.tools/bin/uv``, which scripts/setup.sh makes).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CHECK = """
import json, sys
from importlib import resources
import lerobot_chopsticks
from lerobot_chopsticks.reproduce.pipeline import CONFIGS_DIR
from lerobot_chopsticks.sim.scene import SCENE_XML
configs = resources.files("lerobot_chopsticks") / "configs"
print(json.dumps({
    "package": lerobot_chopsticks.__file__,
    "configs": sorted(p.name for p in configs.iterdir()),
    "configs_dir": str(CONFIGS_DIR),
    "scene": SCENE_XML.is_file(),
}))
"""


def _uv() -> str | None:
    for candidate in (os.environ.get("UV"), shutil.which("uv"), ROOT / ".tools" / "bin" / "uv"):
        if candidate and Path(candidate).is_file():
            return str(candidate)
    return None


@pytest.mark.slow
def test_wheel_ships_the_configs_and_the_mjcf(tmp_path):
    uv = _uv()
    if uv is None:
        pytest.skip("uv not found (PATH, $UV or .tools/bin/uv)")
    tracked = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split("\0")
    src = tmp_path / "src"
    for name in filter(None, tracked):
        path = ROOT / name
        if path.is_symlink() or not path.exists():  # configs -> lerobot_chopsticks/configs
            continue
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, src / name)
    python = sys._base_executable  # the interpreter behind this venv: same version and ABI
    run = {"check": True, "capture_output": True, "text": True}
    subprocess.run(
        [uv, "build", "--wheel", "--offline", "--python", python, "--out-dir", str(tmp_path / "dist")],
        cwd=src,
        **run,
    )
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    venv = tmp_path / "venv"
    subprocess.run([uv, "venv", "-q", "--offline", "--python", python, str(venv)], **run)
    subprocess.run(
        [
            uv,
            "pip",
            "install",
            "-q",
            "--offline",
            "--no-deps",
            "--python",
            str(venv / "bin" / "python"),
            str(wheel),
        ],
        **run,
    )
    env = {**os.environ, "PYTHONPATH": sysconfig.get_paths()["purelib"]}
    out = subprocess.run([str(venv / "bin" / "python"), "-c", CHECK], cwd=tmp_path, env=env, **run).stdout
    found = json.loads(out.strip().splitlines()[-1])
    site = venv / "lib"
    assert Path(found["package"]).is_relative_to(site), found
    shipped = {p.name for p in (ROOT / "lerobot_chopsticks" / "configs").iterdir()}
    assert set(found["configs"]) == shipped and "bc_objc_noise.json" in shipped
    assert Path(found["configs_dir"]).is_relative_to(site) and found["scene"]
