"""The help text of a script's flags from its ``Args`` dataclass: the string under each field."""

from __future__ import annotations

import ast
import inspect

__all__ = ["field_docs"]


def field_docs(cls: type) -> dict[str, str]:
    """``{field: docstring}`` of the string literal that follows each annotated field of ``cls``."""
    body = ast.parse(inspect.getsource(cls)).body[0].body
    docs = {}
    for node, after in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)):
            docs[node.target.id] = " ".join(after.value.value.split())
    return docs
