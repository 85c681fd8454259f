"""The command line works from a wheel, outside the checkout.

Builds a wheel of this tree, installs it (no dependencies) into a fresh venv whose only other
packages are the current environment's (reached through a ``.pth`` path, so the current
environment's editable ridegym is never imported), proves ``ridegym`` is the wheel's copy, then
from an empty folder runs ``--version``, every command's ``--help`` and ``benchmark --quick``.
Slow (about 30-60 s, most of it the quick benchmark), and part of the CI run.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from ridegym.cli import COMMANDS

ROOT = Path(__file__).resolve().parent.parent
IGNORE = shutil.ignore_patterns(".git", ".venv", "results", "runs", "logs", "build", "dist", "*.egg-info",
                                "checkpoints", "tb", ".pytest_cache", ".ruff_cache", ".hypothesis", "*.nbi", "*.nbc")

pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, env: dict, timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc


def _copy_kernel_cache(installed: Path) -> None:
    """Give the installed kernels the checkout's numba cache (same sources, same mtimes), so the
    run does not compile them again; without it the test is only slower."""
    for nb_file in (ROOT / "ridegym").rglob("__pycache__/*.nb[ic]"):
        target = installed / nb_file.relative_to(ROOT)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(nb_file, target)
    for source in (ROOT / "ridegym").rglob("*.py"):
        copy = installed / source.relative_to(ROOT)
        if copy.is_file() and copy.stat().st_size == source.stat().st_size:
            stat = source.stat()
            os.utime(copy, ns=(stat.st_atime_ns, stat.st_mtime_ns))


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=IGNORE)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp / "dist"),
          str(src)], cwd=tmp, env=dict(os.environ))
    (wheel,) = (tmp / "dist").glob("ridegym-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp, env=dict(os.environ))
    python = venv / "bin" / "python"
    purelib = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=tmp,
                        env=dict(os.environ)).stdout.strip())
    # the dependencies: the current environment's site-packages as plain paths (its .pth files,
    # among them the editable ridegym's, are not processed for a path added this way)
    deps = [p for p in {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages()}
            if Path(p).is_dir()]
    (purelib / "zz_dependencies.pth").write_text("\n".join(sorted(deps)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q", str(wheel)], cwd=tmp,
         env=dict(os.environ))
    _copy_kernel_cache(purelib)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(OMP_NUM_THREADS="1", MPLBACKEND="Agg", PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    work = tmp / "elsewhere"
    work.mkdir()
    return venv, purelib, env, work


def test_ridegym_is_the_wheels_copy(wheel_venv):
    venv, purelib, env, work = wheel_venv
    out = _run([str(venv / "bin" / "python"), "-c",
                "import ridegym, ridegym.agents, ridegym.lookup_tables; "
                "print(ridegym.__file__, ridegym.agents.__file__, ridegym.lookup_tables.__file__)"],
               cwd=work, env=env).stdout.split()
    assert all(Path(p).is_relative_to(purelib) for p in out), out
    assert not (purelib / "scripts").exists()
    assert (purelib / "ridegym" / "py.typed").is_file()


def test_the_wheel_installs_one_import_name_within_its_size(wheel_venv):
    """One top-level package (the lab and the tables inside it), the registry's policies as
    deployment copies without their weights, no ablation variants; the wheel under 10 MB."""
    venv, purelib, env, work = wheel_venv
    (wheel,) = (purelib.parents[3] / "dist").glob("ridegym-*.whl")  # tmp/venv/lib/python3.x/site-packages
    assert wheel.stat().st_size <= 10 * 2**20, wheel.stat().st_size
    import zipfile

    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert top == {"ridegym"}, top
    assert any(n.startswith("ridegym/agents/policies/") and n.endswith("policy.onnx") for n in names)
    assert not any(n.endswith("weights.safetensors") or "/ablation/" in n for n in names)
    out = _run([str(venv / "bin" / "python"), "-c",
                "from ridegym.controllers.policy import PolicyController; from ridegym.agents.benchmark import POLICY_DIR; "
                "p = PolicyController.load(sorted(POLICY_DIR.glob('mpc_distilled_delay0ms_seed*'))[0]); "
                "print(p.folder.weights is None)"], cwd=work, env=env).stdout.split()
    assert out == ["True"]


HELP_ALL = """
import contextlib, io, sys
from ridegym.cli import COMMANDS, main
for name in COMMANDS:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([name, "--help"])
    missing = status == 2 and "this build has no" in err.getvalue()  # a module other work adds
    if not missing and (status != 0 or "usage: ridegym" not in out.getvalue()):
        sys.exit(f"{name}: status {status}: {err.getvalue()}")
    print(name, "missing" if missing else "ok")
"""


def test_every_command_help_from_the_wheel(wheel_venv):
    venv, _, env, work = wheel_venv
    assert _run([str(venv / "bin" / "ridegym"), "--version"], cwd=work, env=env).stdout.startswith("ridegym ")
    lines = _run([str(venv / "bin" / "python"), "-c", HELP_ALL], cwd=work, env=env).stdout.split("\n")
    assert {line.split()[0] for line in lines if line} == set(COMMANDS)
    assert "benchmark ok" in lines and "validate ok" in lines
    assert not list(work.iterdir())


def test_quick_benchmark_from_the_wheel(wheel_venv):
    venv, _, env, work = wheel_venv
    out = work.parent / "bench"
    # the passive base and a shipped policy (the package data: its folder and graph) at one delay
    proc = _run([str(venv / "bin" / "ridegym"), "benchmark", "--quick", "--controllers", "passive_base",
                 "mpc_distilled_3ms_command", "--delays-ms", "3", "--delay-models", "command", "--out-dir", str(out)],
                cwd=work, env=env, timeout=600)
    assert "episodes in" in proc.stdout and "1.000 = passive base" in proc.stdout
    assert {"benchmark.csv", "summary.md", "bars_delay3ms_command.png"} <= {p.name for p in out.iterdir()}
    assert not list(work.iterdir())
