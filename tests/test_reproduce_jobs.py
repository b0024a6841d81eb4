"""The job runner of ``reproduce`` (:mod:`lerobot_chopsticks.reproduce.jobs`): its engines (a local
pool, Ray) and Ctrl-C. The toy jobs are in ``jobs_helpers.py``, which the workers import by name."""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import jobs_helpers
import pytest

from lerobot_chopsticks.reproduce.jobs import ExecutorError, Job, Stages, executor, run_jobs

ROOT = Path(__file__).resolve().parents[1]
# The package and jobs_helpers for the processes the tests start (a checkout's package shadows
# an installed one, as in a git worktree).
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run_toy_jobs(out: Path, kind: str, address: str | None = None) -> tuple[dict, dict]:
    """The stage records (less their seconds) and the files the toy jobs leave in ``out``."""
    stages = Stages(out)
    with executor(kind, 2, address) as pool:
        run_jobs(pool, stages, jobs_helpers.toy_jobs(out), "toy")
    records = {
        path.name: {k: v for k, v in json.loads(path.read_text()).items() if k != "seconds"}
        for path in stages.dir.iterdir()
    }
    files = {
        str(path.relative_to(out)): path.read_text()
        for path in out.rglob("*.txt")
        if not path.is_relative_to(stages.dir)
    }
    return records, files


@pytest.fixture
def ray_head(ray_alone, tmp_path, monkeypatch):
    """A Ray head of 2 CPUs started by ``ray start``, as on a cluster: its workers import the
    package from its environment. ``ray stop --force`` stops every Ray instance of this machine.

    Ray >= 2.61 starts a head only with the cluster's token (``ray start`` does not make one): the
    head and this process read it from ``RAY_AUTH_TOKEN_PATH``, not the user's ``~/.ray``."""
    pytest.importorskip("ray")
    token = tmp_path / "ray_auth_token"
    token.write_text(secrets.token_hex(32))
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", str(token))
    ray_cli = str(Path(sys.executable).parent / "ray")
    port = _free_port()
    start = [ray_cli, "start", "--head", f"--port={port}", "--num-cpus=2"]
    start += ["--include-dashboard=false", "--disable-usage-stats"]
    env = {**ENV, "RAY_AUTH_TOKEN_PATH": str(token)}
    try:
        started = subprocess.run(start, env=env, capture_output=True, text=True, timeout=180)
        assert started.returncode == 0, f"ray start failed:\n{started.stdout}\n{started.stderr}"
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray_cli, "stop", "--force"], env=env, capture_output=True, timeout=180)


@pytest.mark.slow
def test_ray_runs_the_jobs_as_the_local_pool_does(tmp_path, ray_head):
    local = _run_toy_jobs(tmp_path / "local", "local")
    ray = _run_toy_jobs(tmp_path / "ray", "ray", ray_head)
    assert ray == local
    records, files = local
    assert files == {
        "a/a.txt": "a.txt",
        "b.txt": "b.txt",
        "c.txt": "c.txta.txtb.txt",
        "d/d.txt": "d.txtc.txta.txtb.txt",
    }
    # _init_worker ran in the Ray workers too: one torch thread each
    assert records["d.json"] == {"stage": "d", "bytes": 20, "torch_threads": 1}


@pytest.mark.slow
def test_a_failed_job_kills_the_running_ones(tmp_path):
    """Their results would go unrecorded: run_jobs raises as soon as one job fails."""
    slow = tmp_path / "started" / "slow"
    jobs = [
        Job("slow", jobs_helpers.started, (tmp_path, "slow", 300)),
        Job("fails", jobs_helpers.fail_once_running, (slow,)),
    ]
    with pytest.raises(RuntimeError, match="toy failure"), executor("local", 2) as pool:
        run_jobs(pool, Stages(tmp_path), jobs, "toy")
    assert time.time() - slow.stat().st_mtime < 30
    with pytest.raises(ProcessLookupError):
        os.kill(int(slow.read_text()), 0)
    assert not any(Stages(tmp_path).dir.iterdir())


def test_a_ray_address_that_does_not_answer_is_one_line_naming_it():
    pytest.importorskip("ray")
    port = _free_port()  # closed: nothing listens (ray.init would wait on it forever)
    with (
        pytest.raises(
            ExecutorError, match=rf"^no Ray cluster answers at 127.0.0.1:{port}: Connection refused$"
        ),
        executor("ray", 1, f"127.0.0.1:{port}"),
    ):
        pass


def test_ray_without_the_extra_or_another_engine_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails, as without the extra
    with (
        pytest.raises(
            ExecutorError, match=r"^Ray is not installed: pip install 'lerobot_policy_chopsticks\[ray\]'$"
        ),
        executor("ray", 1),
    ):
        pass
    with pytest.raises(ExecutorError, match=r"^no job engine 'dask': local or ray$"), executor("dask", 1):
        pass


# A command that runs jobs_helpers.run (its slow jobs on a local pool), through lerobot-chopsticks' cli.
SLOW_COMMAND = (
    "import sys; from lerobot_chopsticks import cli; "
    "cli.COMMANDS['slow'] = ('jobs_helpers', 'SlowConfig', 'slow jobs'); sys.exit(cli.main(sys.argv[1:]))"
)


@pytest.mark.slow
@pytest.mark.parametrize("to_group", [True, False], ids=["to_its_process_group", "to_the_main_process"])
def test_ctrl_c_stops_the_jobs_at_once_and_exits_130(tmp_path, to_group):
    """SIGINT to the process group, as Ctrl-C in a terminal, or to the main process alone."""
    started = tmp_path / "started"
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_COMMAND, "slow", f"--output_dir={tmp_path}"],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 90
        while len(list(started.glob("slow_*"))) < 2:  # both workers in a 30 s job
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.1)
        time.sleep(0.5)
        before = sorted(path.name for path in started.iterdir())
        (os.killpg if to_group else os.kill)(proc.pid, signal.SIGINT)
        interrupted = time.monotonic()
        _, err = proc.communicate(timeout=30)
        seconds = time.monotonic() - interrupted
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and seconds < 5, (proc.returncode, seconds, err)
    assert "Traceback" not in err and "leaked semaphore" not in err, err
    assert err.splitlines()[-1] == "lerobot-chopsticks slow: interrupted", err
    time.sleep(1)
    assert before == sorted(path.name for path in started.iterdir()) == ["quick", "slow_0", "slow_1"]
    stages = Stages(tmp_path)
    assert stages.done("quick") and not any(stages.done(f"slow:{i}") for i in range(6))
    for name in ("slow_0", "slow_1"):  # the workers are gone
        with pytest.raises(ProcessLookupError):
            os.kill(int((started / name).read_text()), 0)
