#!/usr/bin/env bash
# The type checker on the package as the wheel lays it out: one import package, ridegym, with the
# lab (agents/) and the tables (lookup_tables/) inside it. A checkout keeps those two beside
# ridegym/ (ridegym/__init__.py maps them at run time, which mypy cannot follow), so the check
# runs on a staged copy of links: ridegym/'s own entries plus agents/ and lookup_tables/.
#
#   bash scripts/typecheck.sh            # mypy 2.5 with pyproject.toml's [tool.mypy]
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$PWD"
stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
mkdir "$stage/ridegym"
for entry in ridegym/*; do
    case "$(basename "$entry")" in __pycache__) continue ;; esac
    ln -s "$repo/$entry" "$stage/ridegym/"
done
ln -s "$repo/agents" "$stage/ridegym/agents"
ln -s "$repo/lookup_tables" "$stage/ridegym/lookup_tables"
cd "$stage"
"${MYPY:-$repo/.venv/bin/mypy}" --config-file "$repo/pyproject.toml" --cache-dir "$repo/.mypy_cache" -p ridegym
