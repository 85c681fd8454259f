"""Committed generated docs were made from the current inputs: each records the digest of the
physics sources, controllers, gains and tables it was generated from (ridegym.provenance)."""

from __future__ import annotations

import pytest

from ridegym.provenance import DIGEST_INPUTS, SOURCE_ROOT, inputs_digest, provenance_line, recorded_digest

GENERATED_DOCS = (
    "docs/RESULTS.md", "docs/REPRODUCTION.md", "docs/validation_table.md", "docs/ppo_training.md", "docs/ABLATION.md",
)


@pytest.mark.parametrize("doc", GENERATED_DOCS)
def test_generated_doc_is_fresh(doc):
    path = SOURCE_ROOT / doc
    if not path.is_file():
        pytest.skip(f"{doc} is not in this tree")
    recorded = recorded_digest(path.read_text(encoding="utf-8"))
    assert recorded is not None, f"{doc} records no inputs digest: regenerate it with its --docs command"
    assert recorded == inputs_digest(), (
        f"{doc} was generated from other inputs than the current ones: regenerate it (its --docs command)")


def test_digest_follows_every_input(tmp_path):
    for rel in ("ridegym/dynamics.py", "agents/gains/passive.json", "lookup_tables/a.csv", "agents/policies/p/card.json"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("x")
    (tmp_path / "ridegym" / "cli.py").write_text("not an input")
    before = inputs_digest(tmp_path)
    (tmp_path / "ridegym" / "cli.py").write_text("changed, still not an input")
    assert inputs_digest(tmp_path) == before
    for rel in ("ridegym/dynamics.py", "agents/gains/passive.json", "lookup_tables/a.csv", "agents/policies/p/card.json"):
        (tmp_path / rel).write_text("y")
        after = inputs_digest(tmp_path)
        assert after != before, rel
        before = after


def test_provenance_line_round_trips():
    line = provenance_line()
    assert recorded_digest(f"# title\n\n{line}\n") == inputs_digest()
    assert recorded_digest("# a doc without one\n") is None
    assert "ridegym/dynamics.py" in DIGEST_INPUTS and "lookup_tables/*.csv" in DIGEST_INPUTS
