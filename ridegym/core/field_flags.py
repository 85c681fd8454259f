"""Command-line flags made from a dataclass's fields: one flag per field, so a new field is a new
flag with no edit of the command that shows it.

A field becomes ``--<name-with-dashes>`` when its type is one a command line can give (``bool``,
``int``, ``float``, ``str``, or a ``tuple`` of ``int``); its default is the class's (or the
caller's), its type the field's annotation (else its default's), its help the text the class
gives it (:func:`field_docs`) and its choices the class's ``FIELD_CHOICES`` (``{field: allowed
values}``, read from the module constants). :func:`fields_dataclass` makes a dataclass of such
fields of another one (a training configuration holding the env's settings), which remembers the
class it came from for the help and the choices.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import re
import sys
import textwrap
from collections.abc import Iterable, Mapping
from dataclasses import MISSING, Field, field, fields, make_dataclass
from typing import Any

__all__ = ["FLAG_TYPES", "field_docs", "flag_fields", "fields_dataclass", "add_field_flags", "flag_values",
           "DocFormatter", "parse_into"]

FLAG_TYPES = {"bool": bool, "int": int, "float": float, "str": str}
_ROLE = re.compile(r":[a-z]+:`~?([^`]*)`")


def _plain(text: str) -> str:
    """reST as one plain line: roles reduced to their target's last name, literals unquoted."""
    text = _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1], text)
    return " ".join(text.replace("``", "").split())


def _sources(cls: type) -> list[type]:
    """``cls``, its bases and the classes their fields came from (:func:`fields_dataclass`)."""
    out: list[type] = []
    for klass in cls.__mro__:
        for k in (klass, klass.__dict__.get("FIELD_SOURCE")):
            if isinstance(k, type) and k not in out and k is not object:
                out.append(k)
                if k is not klass:
                    out += [b for b in k.__mro__ if b not in out and b is not object]
    return out


def _after_field_strings(cls: type) -> dict[str, str]:
    """The string literal under each annotated field (a script's ``Args`` documents its fields so)."""
    try:
        body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body  # type: ignore[attr-defined]
    except (OSError, TypeError, IndexError, AttributeError):
        return {}
    docs = {}
    for node, after in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant) and isinstance(after.value.value, str)):
            docs[node.target.id] = _plain(after.value.value)
    return docs


def _param_lines(doc: str) -> dict[str, str]:
    """``:param name: text`` entries of a docstring."""
    found = re.findall(r":param (\w+):(.*?)(?=\n\s*:param |\n\s*:[a-z]+:|\n\s*\n|\Z)", doc, flags=re.S)
    return {name: _plain(text) for name, text in found}


def _table_rows(doc: str) -> dict[str, str]:
    """Rows of reST simple tables in ``doc`` by their first cell: the other cells, joined (a
    module table of ``setting / meaning / range``)."""
    lines = doc.splitlines()
    rows: dict[str, list[str]] = {}
    borders = [i for i, line in enumerate(lines) if re.fullmatch(r"\s*=+( +=+)+\s*", line)]
    for start, end in zip(borders, borders[1:]):
        spans = [m.span() for m in re.finditer(r"=+", lines[start])]
        last = None
        for line in lines[start + 1:end]:
            cells = [line[a:b if k < len(spans) - 1 else None].strip() for k, (a, b) in enumerate(spans)]
            if cells[0]:
                last = cells[0]
                rows[last] = cells[1:]
            elif last is not None:
                rows[last] = [f"{old} {new}".strip() for old, new in zip(rows[last], cells[1:])]
    return {name: _plain("; ".join(c for c in cells if c and c != "-")) for name, cells in rows.items()}


def field_docs(cls: type) -> dict[str, str]:
    """``{field: help}`` of ``cls``'s fields: the string literal under the field, else a
    ``:param field:`` of a class docstring, else the field's row of a table in the defining
    module's docstring (through the bases and the class the fields came from)."""
    names = {f.name for f in fields(cls)}
    docs: dict[str, str] = {}
    for klass in _sources(cls):
        module = sys.modules.get(klass.__module__)
        for found in (_after_field_strings(klass), _param_lines(klass.__doc__ or ""),
                      _table_rows(getattr(module, "__doc__", None) or "")):
            for name, text in found.items():
                if name in names and text:
                    docs.setdefault(name, text)
    return docs


def _flag_type(f: Field) -> tuple[type, bool] | None:
    """``(element type, is a tuple)`` of a field a command line can give, else None: the first
    of bool / int / float / str its annotation names (``tuple[int, ...]`` a tuple of int), else
    its default's type."""
    annotation = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    default = f.default
    if isinstance(default, bool):
        return bool, False
    if annotation.replace(" ", "").startswith("tuple[int,"):
        return (int, True) if isinstance(default, tuple) else None
    for part in annotation.split("|"):
        kind = FLAG_TYPES.get(part.strip())
        if kind is not None and kind is not bool:
            return kind, False
    if type(default) in (int, float, str):
        return type(default), False
    return None


def flag_fields(cls: type, exclude: Iterable[str] = ()) -> tuple[Field, ...]:
    """The fields of dataclass ``cls`` a command line can give (a plain default of a flag type)."""
    skip = set(exclude)
    return tuple(f for f in fields(cls) if f.name not in skip and f.default is not MISSING
                 and _flag_type(f) is not None)


def fields_dataclass(name: str, cls: type, *, exclude: Iterable[str] = (), defaults: Mapping[str, Any] | None = None,
                     frozen: bool = False, module: str | None = None) -> type:
    """A dataclass of :func:`flag_fields` of ``cls`` (its defaults, or ``defaults``), to be the
    base of a configuration that holds them: a field added to ``cls`` is added to it."""
    given = dict(defaults or {})
    spec = [(f.name, f.type, field(default=given.pop(f.name, f.default))) for f in flag_fields(cls, exclude)]
    if given:
        raise ValueError(f"defaults for unknown field(s) {sorted(given)} of {cls.__name__}")
    made = make_dataclass(name, spec, frozen=frozen, namespace={"FIELD_SOURCE": cls, "__doc__": (
        f"The settings of :class:`{cls.__module__}.{cls.__name__}` a command line can give, as fields.")})
    made.__module__ = module or sys._getframe(1).f_globals.get("__name__", __name__)
    return made


def _choices(cls: type) -> dict[str, Iterable[Any]]:
    out: dict[str, Iterable[Any]] = {}
    for klass in reversed(_sources(cls)):
        out |= getattr(klass, "FIELD_CHOICES", None) or {}
    return out


def add_field_flags(parser: argparse.ArgumentParser | Any, cls: type, *, names: Iterable[str] | None = None,
                    exclude: Iterable[str] = (), defaults: Mapping[str, Any] | None = None,
                    helps: Mapping[str, str] | None = None, optional: bool = False) -> tuple[str, ...]:
    """Add one flag per :func:`flag_fields` field of ``cls`` (``names`` alone, in that order, if
    given) to ``parser``; returns the field names.

    :param defaults: defaults other than the class's.
    :param helps: help texts other than :func:`field_docs`'s.
    :param optional: every default None (the flag overrides only when given).
    """
    by_name = {f.name: f for f in flag_fields(cls, exclude)}
    chosen = list(by_name) if names is None else list(names)
    unknown = [n for n in chosen if n not in by_name]
    if unknown:
        raise ValueError(f"{cls.__name__} has no command-line field(s) {unknown}")
    docs = field_docs(cls) | dict(helps or {})
    choices = _choices(cls)
    for name in chosen:
        f = by_name[name]
        kind, is_tuple = _flag_type(f)  # type: ignore[misc]  # flag_fields kept only typed fields
        default = None if optional else (defaults or {}).get(name, f.default)
        flag = "--" + name.replace("_", "-")
        text = docs.get(name, name.replace("_", " ")).replace("%", "%%")  # argparse formats help with %
        if kind is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text)
            continue
        extra: dict[str, Any] = {}
        if is_tuple:
            extra["nargs"] = "+"
            default = list(default) if default is not None else None
        if name in choices:
            extra["choices"] = list(choices[name])
        parser.add_argument(flag, type=kind, default=default, help=text, **extra)
    return tuple(chosen)


def flag_values(args: argparse.Namespace | Mapping[str, Any], names: Iterable[str]) -> dict[str, Any]:
    """The values of the flags of ``names`` (lists of ``nargs`` back to tuples)."""
    values = vars(args) if isinstance(args, argparse.Namespace) else args
    return {n: tuple(values[n]) if isinstance(values[n], list) else values[n] for n in names}


class DocFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Help that keeps a script's docstring as written and shows every flag's default."""


def parse_into(cls: type, description: str | None, argv: list[str] | None = None) -> Any:
    """A script's arguments: ``cls`` (a dataclass, one flag per field, :func:`add_field_flags`)
    made from the command line, its help ``description`` (the script's docstring)."""
    parser = argparse.ArgumentParser(description=description, formatter_class=DocFormatter)
    names = add_field_flags(parser, cls)
    return cls(**flag_values(parser.parse_args(argv), names))
