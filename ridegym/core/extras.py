"""The optional extras: which one installs a missing package, said in one line.

A command that needs an extra (``train``, ``cluster``, ``render``) checks it with
:func:`missing_extra` before it starts work, so a missing package ends it in one line naming
the package and the ``pip install 'ridegym[...]'`` that brings it (status 2).
"""

from __future__ import annotations

import importlib

__all__ = ["EXTRAS", "missing_extra", "missing_package_message"]

#: top-level package -> the extra that installs it ("" for a core dependency)
EXTRAS = {"torch": "train", "stable_baselines3": "train", "rl_zoo3": "train", "optuna": "train",
          "tensorboard": "train", "ray": "cluster", "imageio": "render", "PIL": "render", "onnx": "", "onnxruntime": ""}


def missing_package_message(command: str, exc: ModuleNotFoundError) -> str:
    """One line naming the missing package and the extra that installs it."""
    extra = EXTRAS.get((exc.name or "").split(".")[0])
    hint = f" (install the extra: pip install 'ridegym[{extra}]')" if extra else ""
    return f"ridegym {command}: needs the package {exc.name}{hint}"


def missing_extra(command: str, *modules: str) -> str | None:
    """None when ``modules`` import; else :func:`missing_package_message` for the first that does
    not (a command checks its extra before it starts work, so it ends in one line, status 2)."""
    for module in modules:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            return missing_package_message(command, exc)
    return None
