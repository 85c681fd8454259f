"""Every input costs bounded work: deep JSON, an unanswered Ray address, a killed driver.

Each case reproduced a fault of the earlier code: a deeply nested ``card.json`` ended the
benchmark with a RecursionError; ``--address HOST:PORT`` with nothing listening waited for ever;
a SIGKILL of the benchmark left its forkserver, workers and resource tracker running for ever.
(YAML suites: ``tests/test_suites.py``; a checkpoint of another shape:
``tests/test_training_records.py``.)
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ridegym.agents.parallel import _end_with_driver, probe_ray_address

from ridegym.core.files import load_json_bounded, read_capped

REPO = Path(__file__).resolve().parent.parent


def _nested(depth: int) -> str:
    return '{"files": ' + "[" * depth + "]" * depth + "}"


def test_deep_json_is_refused_naming_the_file(tmp_path: Path):
    card = tmp_path / "card.json"
    card.write_text(_nested(31))  # 32 levels with the outer mapping: the cap
    value = load_json_bounded(card)["files"]
    for _ in range(30):
        (value,) = value
    assert value == []
    for depth in (32, 100_000):  # just over the cap, and deep enough for a RecursionError
        card.write_text(_nested(depth))
        with pytest.raises(ValueError, match=r"card\.json: JSON nested deeper than 32 levels") as info:
            load_json_bounded(card)
        assert "\n" not in str(info.value)
    card.write_text('{"a": "' + "x" * 100 + '"}')
    with pytest.raises(ValueError, match=r"card\.json is \d+ bytes, over the cap of 50 bytes: refused"):
        load_json_bounded(card, max_bytes=50)


def test_benchmark_refuses_a_deep_card_in_one_line(tmp_path: Path, capsys):
    from ridegym.cli import main

    policy = tmp_path / "policies" / "ppo_delay0ms_seed0"
    policy.mkdir(parents=True)
    (policy / "card.json").write_text(_nested(100_000))
    code = main(["benchmark", "--quick", "--controllers", "ppo_0ms", "--delays-ms", "0", "--workers", "1",
                 "--backend", "serial", "--policy-dir", str(policy.parent), "--out-dir", str(tmp_path / "out")])
    # the run's one progress line (the numba cache's state) aside, the refusal is one line
    err = [line for line in capsys.readouterr().err.splitlines() if not line.startswith("ridegym benchmark: numba")]
    assert code == 2 and len(err) == 1 and "card.json: JSON nested deeper" in err[0], err


def _closed_port() -> int:
    """A port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unanswered_ray_address_is_refused_in_one_line():
    port = _closed_port()
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        with pytest.raises(ValueError, match=rf"no Ray cluster answers at {address} \(TCP connect within"):
            probe_ray_address(address)
    probe_ray_address("auto")  # left to Ray
    with socket.socket() as listening:
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        probe_ray_address(f"127.0.0.1:{listening.getsockname()[1]}")


@pytest.mark.slow
def test_benchmark_on_an_unanswered_ray_address_exits_2():
    pytest.importorskip("ray")
    address = f"127.0.0.1:{_closed_port()}"
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-m", "ridegym", "benchmark", "--quick", "--controllers", "passive_base",
                           "--delays-ms", "0", "--workers", "1", "--backend", "ray", "--address", address,
                           "--out-dir", "out"], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    last = done.stderr.strip().splitlines()[-1]  # after the progress bar's lines
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr[-2000:]
    assert last.startswith(f"ridegym benchmark: no Ray cluster answers at {address}"), last


def _watched_worker(driver_pid: int) -> None:
    _end_with_driver(driver_pid, interval_s=0.05)
    time.sleep(120)


def test_a_pool_worker_ends_once_its_driver_is_gone():
    gone = subprocess.Popen(["true"])
    gone.wait()  # a pid no process has any more
    worker = multiprocessing.get_context("fork").Process(target=_watched_worker, args=(gone.pid,))
    worker.start()
    worker.join(timeout=60)
    alive = worker.is_alive()
    if alive:
        worker.kill()
        worker.join()
    assert not alive and worker.exitcode == 1


def _session_processes(sid: int) -> list[str]:
    """Live processes of session ``sid`` (zombies excluded), as ``pid command``."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            command = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:100]
        except (OSError, IndexError):
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            found.append(f"{entry} {command}")
    return found


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads /proc")
def test_a_killed_benchmark_leaves_no_process(tmp_path: Path):
    env = {k: v for k, v in os.environ.items() if k != "RIDEGYM_QUIET_WORKERS"}
    env |= dict(PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    main = subprocess.Popen([sys.executable, "-m", "ridegym", "benchmark", "--controllers", "passive_base", "skyhook",
                             "--delays-ms", "0", "--control-rates-hz", "100", "--workers", "2", "--backend", "process",
                             "--out-dir", str(tmp_path / "out")], cwd=tmp_path, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # the workers are quiet during a run: wait until the pool stands (driver, forkserver,
        # resource tracker and both workers in the run's session)
        deadline = time.monotonic() + 120
        while len(_session_processes(main.pid)) < 5 and main.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert main.poll() is None, "the benchmark ended before its workers started"
        assert len(_session_processes(main.pid)) >= 5  # driver, forkserver, resource tracker, 2 workers
        main.send_signal(signal.SIGKILL)
        main.wait()
        deadline = time.monotonic() + 15
        while _session_processes(main.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert _session_processes(main.pid) == []
    finally:
        if main.poll() is None:
            main.kill()
            main.wait()
        for line in _session_processes(main.pid):  # what this test started, by pid
            os.kill(int(line.split()[0]), signal.SIGKILL)
        main.stderr.close()  # only now: a closed pipe would end a worker that writes to it


def test_training_inputs_are_read_with_the_caps(tmp_path, capsys):
    """The hyperparameter YAML and the --baselines-json file go through the bounded readers: an
    alias bomb or a deep nesting is refused naming the file, never expanded."""
    from ridegym.agents.ppo import load_hyperparams
    from ridegym.agents.train_cli import parse_args

    bomb = tmp_path / "ppo.yml"
    bomb.write_text("a: &a [1, 1]\nb: [*a, *a]\n")
    with pytest.raises(ValueError, match="ppo.yml"):
        load_hyperparams(bomb)
    deep = tmp_path / "baselines.json"
    deep.write_text("[" * 200 + "]" * 200)
    with pytest.raises(SystemExit) as exc:
        parse_args(["--baselines-json", str(deep)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--baselines-json" in err and "deeper than" in err


def test_the_capped_reader_refuses_a_fifo_and_a_link_in_one_line(tmp_path: Path):
    """One reader for every capped file: a FIFO is refused without blocking on it, a symbolic
    link where links are not allowed (a policy folder's files), each message one line naming the file."""
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"pipe\.json is not a regular file: refused"):
        read_capped(fifo, 100)
    target = tmp_path / "real.json"
    target.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    assert read_capped(link, 100) == b"{}"
    with pytest.raises(ValueError, match=r"link\.json is a symbolic link: refused") as info:
        read_capped(link, 100, follow_links=False)
    assert "\n" not in str(info.value)
