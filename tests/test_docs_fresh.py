"""Committed generated docs report what the code does now: each records the digest of the data and
the stored behaviour probe it was made with (ridegym.agents.provenance), and the stored probe matches a
new run of it (ridegym.agents.behaviour_probe): a comment changes neither, a physics change moves the probe."""

from __future__ import annotations

import json

import pytest
from ridegym.agents import behaviour_probe
from ridegym.agents.behaviour_probe import PROBE_FILE, compare_probes, load_probe, refresh_for, run_probe
from ridegym.agents.provenance import DIGEST_INPUTS, SOURCE_ROOT, inputs_digest, provenance_line, recorded_digest

GENERATED_DOCS = (
    "docs/RESULTS.md", "docs/REPRODUCTION.md", "docs/validation_table.md", "docs/ppo_training.md", "docs/ABLATION.md",
)


@pytest.fixture(scope="module")
def probe():
    return run_probe()


@pytest.mark.parametrize("doc", GENERATED_DOCS)
def test_generated_doc_is_fresh(doc):
    path = SOURCE_ROOT / doc
    if not path.is_file():
        pytest.skip(f"{doc} is not in this tree")
    recorded = recorded_digest(path.read_text(encoding="utf-8"))
    assert recorded is not None, f"{doc} records no inputs digest: regenerate it with its --docs command"
    assert recorded == inputs_digest(), (
        f"{doc} was generated from other data or another behaviour probe than the current ones: regenerate it "
        "(its --docs command)")


def test_stored_probe_matches_the_code(probe):
    stored = load_probe()
    if stored is None:
        pytest.skip("no stored probe in this tree")
    changes = compare_probes(stored, probe)
    assert changes == [], (f"the behaviour moved ({len(changes)} differences, e.g. {changes[:3]}): regenerate the "
                           "docs (each --docs command refreshes docs/behaviour_probe.json)")


def test_probe_covers_every_controller_kind_and_delay(probe):
    from ridegym.controllers.registry import controller_names

    rows = [dict(zip(probe["columns"], r)) for r in probe["rows"]]
    assert {r["controller"] for r in rows} == set(controller_names("benchmark"))
    assert {r["delay"] for r in rows} == {"0 ms", "3 ms thesis", "3 ms command"}
    assert {r["control_hz"] for r in rows if r["controller"] == "skyhook"} == {100, 1000}
    assert all(isinstance(r["front_grip_index"], float) for r in rows if not r["failed"])


def test_probe_sees_a_physics_change_not_a_tolerance_wobble(probe):
    col = probe["columns"].index("front_grip_index")
    wobble = json.loads(json.dumps(probe))
    wobble["rows"][0][col] *= 1 + 1e-12  # another CPU's last bits
    assert compare_probes(probe, wobble) == []
    moved = json.loads(json.dumps(probe))
    moved["rows"][0][col] *= 1 + 1e-6  # a change of the model
    changes = compare_probes(probe, moved)
    assert len(changes) == 1 and "front_grip_index" in changes[0]
    fewer = {"columns": probe["columns"], "rows": probe["rows"][1:]}
    assert any("gone" in c for c in compare_probes(probe, fewer))


def test_refresh_keeps_an_agreeing_probe_and_rewrites_a_moved_one(tmp_path, monkeypatch, probe):
    docs = tmp_path / "docs"
    docs.mkdir()
    path = docs / "behaviour_probe.json"
    monkeypatch.setattr(behaviour_probe, "PROBE_FILE", path)
    monkeypatch.setattr(behaviour_probe, "run_probe", lambda: probe)
    assert refresh_for(tmp_path / "elsewhere.md") == [] and not path.exists()  # not a docs run
    assert refresh_for(docs / "RESULTS.md") == ["no stored probe"]
    written = path.read_bytes()
    assert compare_probes(json.loads(written), probe) == []
    assert refresh_for(docs / "RESULTS.md") == [] and path.read_bytes() == written  # kept byte for byte
    col = probe["columns"].index("rear_grip_index")
    moved = json.loads(written)
    moved["rows"][2][col] *= 1.01
    monkeypatch.setattr(behaviour_probe, "run_probe", lambda: moved)
    assert len(refresh_for(docs / "RESULTS.md")) == 1 and path.read_bytes() != written


def test_digest_follows_the_data_and_the_probe_not_the_code(tmp_path):
    for rel in ("docs/behaviour_probe.json", "agents/gains/passive.json", "lookup_tables/a.csv",
                "agents/policies/p/card.json", "ridegym/envs/suite_files/s.yaml"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("x")
    (tmp_path / "ridegym" / "dynamics.py").write_text("# a comment")
    before = inputs_digest(tmp_path)
    (tmp_path / "ridegym" / "dynamics.py").write_text("# another comment")
    assert inputs_digest(tmp_path) == before
    for rel in ("docs/behaviour_probe.json", "agents/gains/passive.json", "lookup_tables/a.csv",
                "agents/policies/p/card.json", "ridegym/envs/suite_files/s.yaml"):
        (tmp_path / rel).write_text("y")
        after = inputs_digest(tmp_path)
        assert after != before, rel
        before = after


def test_digest_follows_the_default_settings(monkeypatch):
    from ridegym.agents import provenance

    before = inputs_digest()
    monkeypatch.setattr(provenance, "default_settings_text", lambda: "{\"changed\": true}")
    assert inputs_digest() != before


def test_provenance_line_round_trips():
    line = provenance_line()
    assert recorded_digest(f"# title\n\n{line}\n") == inputs_digest()
    assert recorded_digest("# a doc without one\n") is None
    assert "docs/behaviour_probe.json" in DIGEST_INPUTS and "lookup_tables/*.csv" in DIGEST_INPUTS
    assert PROBE_FILE == SOURCE_ROOT / "docs" / "behaviour_probe.json"


def test_every_digest_pattern_finds_its_files():
    """Each pattern of the digest matches files of this checkout (a pattern that matches nothing
    would leave its data out of every provenance line unnoticed)."""
    from ridegym.lookup_tables import TABLE_DIR

    from ridegym.core.paths import LAB_DIR

    for pattern in DIGEST_INPUTS:
        assert list(SOURCE_ROOT.glob(pattern)), pattern
    assert (TABLE_DIR / "thesis_table_4_1.csv").is_file() and (LAB_DIR / "gains" / "semi_active.json").is_file()
