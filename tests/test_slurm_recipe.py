"""The Slurm recipe's commands, run here: ``scripts/slurm/ray_node.sh`` starts a Ray head on a
port of its own and a worker node with another temp folder, waits for both, and the installed
command line runs the benchmark on that cluster through ``--address HOST:PORT``. Both nodes are
stopped by their process ids at the end, pass or fail (no ``ray stop``, which would stop every
Ray instance of the user on the machine).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
NODE_SH = REPO / "scripts" / "slurm" / "ray_node.sh"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """End a node started here: its process group (ray start --block and what it started)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


def _ours_running(tmp: Path) -> list[int]:
    """Processes whose command line names one of this test's temp folders."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if str(tmp).encode() in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def test_scripts_are_valid_bash():
    for script in sorted((REPO / "scripts" / "slurm").iterdir()):
        done = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True)
        assert done.returncode == 0, (script.name, done.stderr)


@pytest.mark.heavy  # minutes: two Ray nodes and a benchmark through them (pytest -m heavy)
def test_head_and_worker_nodes_run_the_benchmark_through_host_port(tmp_path_factory):
    pytest.importorskip("ray")  # here, not at the top: the bash check needs no Ray, so collection skips its import
    tmp = Path(f"/tmp/rgslurm{os.getpid()}")  # short: Ray's unix sockets live in the temp folders
    out = tmp_path_factory.mktemp("bench")
    port = _free_port()
    address = f"127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1", RIDEGYM_RAY_IP="127.0.0.1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("RAY_ADDRESS", None)
    nodes = []
    try:
        # as ray_cluster.sbatch does: the head, wait for it, a worker, wait for both
        for role, where, n in (("head", str(port), 1), ("worker", address, 2)):
            nodes.append(subprocess.Popen([str(NODE_SH), role, where, "1"], env=env | {"RIDEGYM_RAY_TMP": f"{tmp}{role}"},
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
            wait = subprocess.run([str(NODE_SH), "wait", address, str(n), "240"], env=env, capture_output=True,
                                  text=True, timeout=300)
            assert wait.returncode == 0, wait.stderr[-2000:]
        assert "2 nodes, 2 CPUs" in wait.stdout
        assert _ours_running(tmp)  # (so that the check after the stop means something)
        done = subprocess.run([sys.executable, "-m", "ridegym", "benchmark", "--quick", "--delays-ms", "0", "--controllers",
                               "passive_base", "skyhook", "--backend", "ray", "--address", address, "--out-dir", str(out)],
                              env=env, cwd=out, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr[-3000:]
        assert (out / "benchmark.csv").is_file()
        assert "'auto'" not in done.stderr  # an explicit address: no warning
    finally:
        for proc in reversed(nodes):
            _stop(proc)
    deadline = time.monotonic() + 30
    while _ours_running(tmp) and time.monotonic() < deadline:
        time.sleep(1)
    assert not _ours_running(tmp), "a Ray process of this test outlived its node"
