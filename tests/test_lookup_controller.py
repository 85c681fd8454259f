"""Lookup-table controllers: interpolation, clamping, the thesis's construction, the loader, and
the regenerated tables (including the generator's checkpoint and resume)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from ridegym.lookup_tables import TABLE_DIR

from ridegym.controllers.lookup import (
    REGENERATED_GRID_FILES,
    THESIS_GRID_FILES,
    RegeneratedLookupTable,
    ThesisLookupTable,
    bank_plus_brake_damping,
    load_lookup_csv,
)
from ridegym.controllers.passive import THESIS_DAMPING_COLUMNS as DAMP
from ridegym.physics.observation import N_SENSORS, OBS_BANK, OBS_BRAKE

ROOT = Path(__file__).resolve().parent.parent


def thesis_cell(delay_ms, bank, brake):
    df = pd.read_csv(TABLE_DIR / THESIS_GRID_FILES[delay_ms])
    row = df[(df.bank_angle_deg == bank) & (df.brake_pressure_bar == brake)]
    assert len(row) == 1
    return row[list(DAMP)].to_numpy(dtype=float)[0] * 1000.0


@pytest.mark.parametrize("delay_ms", [0, 3])
def test_grid_nodes_equal_the_csv_in_n_s_per_m(delay_ms):
    c = ThesisLookupTable(delay_ms)
    for bank, brake in [(0, 0), (10, 3), (20, 7), (30, 9), (40, 12), (50, 14)]:
        np.testing.assert_allclose(c.damping_at(bank, brake), thesis_cell(delay_ms, bank, brake), rtol=1e-12)


def test_spot_values_from_the_appendices():
    # Appendix B (Table 7-1), 0 deg 2 bar: 7.056 / 6.331 / 4.380 / 4.325 N s/mm
    np.testing.assert_allclose(ThesisLookupTable(0).damping_at(0, 2), [7056.0, 6331.0, 4380.0, 4325.0])
    # Appendix D (Table 7-8), 0 deg 0 bar: 7.353 / 7.034 / 6.702 / 6.293 N s/mm
    np.testing.assert_allclose(ThesisLookupTable(3).damping_at(0, 0), [7353.0, 7034.0, 6702.0, 6293.0])


@pytest.mark.parametrize("delay_ms", [0, 3])
def test_bilinear_between_nodes(delay_ms):
    c = ThesisLookupTable(delay_ms)
    corners = [thesis_cell(delay_ms, b, p) for b in (10, 20) for p in (4, 5)]
    np.testing.assert_allclose(c.damping_at(15, 4.5), np.mean(corners, axis=0), rtol=1e-12)
    # along one edge: linear in bank at a node pressure
    expected = 0.3 * thesis_cell(delay_ms, 30, 6) + 0.7 * thesis_cell(delay_ms, 40, 6)
    np.testing.assert_allclose(c.damping_at(37, 6), expected, rtol=1e-12)
    # linear in brake at a node bank angle
    expected = 0.75 * thesis_cell(delay_ms, 50, 11) + 0.25 * thesis_cell(delay_ms, 50, 12)
    np.testing.assert_allclose(c.damping_at(50, 11.25), expected, rtol=1e-12)


def test_clamping_and_lean_either_way():
    c = ThesisLookupTable(0)
    np.testing.assert_array_equal(c.damping_at(70, 20), thesis_cell(0, 50, 14))
    np.testing.assert_array_equal(c.damping_at(-70, -3), thesis_cell(0, 50, 0))
    np.testing.assert_array_equal(c.damping_at(-30, 5), c.damping_at(30, 5))
    np.testing.assert_array_equal(c.damping_at(25, 14.5), c.damping_at(25, 14))


def test_act_reads_bank_and_brake_from_the_observation():
    c = ThesisLookupTable(3)
    o = np.zeros(N_SENSORS, dtype=np.float32)
    o[OBS_BANK], o[OBS_BRAKE] = -35.0, 7.5
    np.testing.assert_allclose(c.act(o), c.damping_at(35.0, 7.5))


@pytest.mark.parametrize("delay_ms", [0, 3])
def test_bank_plus_brake_reproduces_the_grid(delay_ms):
    """Table 4-18 / 4-20 plus the accumulated Table 4-19 changes = Appendix B / D, within the
    tables' print rounding (changes printed to 0.001 N s/mm, accumulated over up to 14 rows)."""
    grid = ThesisLookupTable(delay_ms, "grid")
    construction = ThesisLookupTable(delay_ms, "bank_plus_brake")
    for bank in range(0, 51, 10):
        for brake in range(15):
            np.testing.assert_allclose(construction.damping_at(bank, brake), grid.damping_at(bank, brake), atol=2.5)
    # between nodes the two agree as closely
    for bank, brake in [(5, 0.5), (27, 8.3), (44, 13.9)]:
        np.testing.assert_allclose(construction.damping_at(bank, brake), grid.damping_at(bank, brake), atol=2.5)


def test_bank_plus_brake_at_zero_pressure_is_the_bank_table():
    g = bank_plus_brake_damping(3)
    t420 = pd.read_csv(TABLE_DIR / "thesis_table_4_20.csv")
    np.testing.assert_allclose(g.damping_n_s_per_m[:, 0, :], t420[list(DAMP)].to_numpy() * 1000.0)


def test_invalid_settings():
    with pytest.raises(ValueError, match="delay_ms"):
        ThesisLookupTable(5)
    with pytest.raises(ValueError, match="mode"):
        ThesisLookupTable(0, "nearest")


# ------------------------------------------------------------------ loader
def _write_grid(path, drop_column=None, drop_cell=None, header=""):
    rows = [dict(bank_angle_deg=b, brake_pressure_bar=p, front_compression_nsmm=1.0 + b / 100,
                 front_rebound_nsmm=2.0, rear_compression_nsmm=3.0 + p / 10, rear_rebound_nsmm=4.0,
                 average_grip_index=1.5) for b in (0, 25, 50) for p in (0, 7, 14)]
    df = pd.DataFrame(rows)
    if drop_cell is not None:
        df = df[~((df.bank_angle_deg == drop_cell[0]) & (df.brake_pressure_bar == drop_cell[1]))]
    if drop_column is not None:
        df = df.drop(columns=drop_column)
    path.write_text(header + df.to_csv(index=False))
    return path


def test_loader_reads_a_valid_table_with_a_commented_header(tmp_path):
    path = _write_grid(tmp_path / "ok.csv", header='# a comment line\n# damper_delay_ms: 3\n# command: "make it"\n')
    grid = load_lookup_csv(path)
    assert grid.provenance == {"damper_delay_ms": 3, "command": "make it"}
    np.testing.assert_array_equal(grid.bank_angles_deg, [0, 25, 50])
    np.testing.assert_allclose(grid.damping_at(25, 7), [1250.0, 2000.0, 3700.0, 4000.0])
    np.testing.assert_allclose(RegeneratedLookupTable(path).damping_at(12.5, 3.5), [1125.0, 2000.0, 3350.0, 4000.0])


def test_loader_names_a_missing_column(tmp_path):
    path = _write_grid(tmp_path / "no_column.csv", drop_column="rear_rebound_nsmm")
    with pytest.raises(ValueError, match=r"no_column\.csv.*rear_rebound_nsmm"):
        load_lookup_csv(path)


def test_loader_names_a_hole_in_the_grid(tmp_path):
    path = _write_grid(tmp_path / "hole.csv", drop_cell=(25, 7))
    with pytest.raises(ValueError, match=r"hole\.csv.*bank_angle_deg=25, brake_pressure_bar=7"):
        load_lookup_csv(path)


def test_loader_names_an_empty_cell_value(tmp_path):
    path = _write_grid(tmp_path / "blank.csv")
    text = path.read_text().splitlines()
    fields = text[5].split(",")
    fields[3] = ""  # front_rebound_nsmm of the 5th data row
    text[5] = ",".join(fields)
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(ValueError, match=r"blank\.csv.*front_rebound_nsmm"):
        load_lookup_csv(path)


def test_loader_rejects_duplicates_and_missing_files(tmp_path):
    path = _write_grid(tmp_path / "dup.csv")
    path.write_text(path.read_text() + "0,0,1,2,3,4,1.5\n")
    with pytest.raises(ValueError, match=r"dup\.csv.*appears twice"):
        load_lookup_csv(path)
    with pytest.raises(ValueError, match="does not exist"):
        load_lookup_csv(tmp_path / "absent.csv")


# ------------------------------------------------------------------ regenerated tables
@pytest.mark.parametrize("delay_ms", [0, 3])
def test_regenerated_table_loads(delay_ms):
    path = TABLE_DIR / REGENERATED_GRID_FILES[delay_ms]
    c = RegeneratedLookupTable(delay_ms)
    assert c.grid.damping_n_s_per_m.shape == (6, 15, 4)
    assert np.all(c.grid.damping_n_s_per_m >= 200.0 - 1e-6) and np.all(c.grid.damping_n_s_per_m <= 30_000.0 + 1e-6)
    prov = c.grid.provenance
    assert prov["damper_delay_ms"] == delay_ms and prov["complete"] is True
    for key in ("command", "date_utc", "ridegym_version", "git_commit", "seeds", "physics_hz", "objective"):
        assert key in prov
    assert RegeneratedLookupTable(path).damping_at(20, 5) == pytest.approx(c.damping_at(20, 5))


def _load_generator():
    from ridegym.agents import lookup_generation

    return lookup_generation


def test_generator_checkpoints_and_resumes(tmp_path, monkeypatch):
    gen = _load_generator()
    calls = []
    real = gen.optimise_cell

    def crash_after_two(job):
        if len(calls) == 2:
            raise KeyboardInterrupt("simulated kill")
        calls.append((job["bank_angle_deg"], job["brake_pressure_bar"]))
        return real(job)

    args = dict(delays_ms=[3.0], banks_deg=[0.0, 50.0], brakes_bar=[0.0, 14.0], objective="average",
                physics_hz=1000.0, duration_s=0.2, seed=0, workers=1, out_dir=tmp_path, progress=False)
    monkeypatch.setattr(gen, "optimise_cell", crash_after_two)
    with pytest.raises(KeyboardInterrupt):
        gen.make_tables(**args)
    partial = tmp_path / "ridegym_delay_3ms.partial.csv"
    first = pd.read_csv(partial, comment="#")
    assert len(first) == 2 and not (tmp_path / "ridegym_delay_3ms.csv").exists()

    calls.clear()
    monkeypatch.setattr(gen, "optimise_cell", lambda job: (calls.append(job["bank_angle_deg"]), real(job))[1])
    paths = gen.make_tables(**args)
    assert len(calls) == 2  # only the two missing cells were run
    assert not partial.exists()
    grid = load_lookup_csv(paths[3.0])
    assert grid.damping_n_s_per_m.shape == (2, 2, 4)
    final = pd.read_csv(paths[3.0], comment="#")
    kept = final.merge(first, on=["bank_angle_deg", "brake_pressure_bar"], suffixes=("", "_first"))
    np.testing.assert_array_equal(kept["front_compression_nsmm"], kept["front_compression_nsmm_first"])
    # a cell optimised in one go equals the resumed one (cells are independent)
    again = real(dict(delay_ms=3.0, bank_angle_deg=50.0, brake_pressure_bar=14.0, objective="average",
                      physics_hz=1000.0, duration_s=0.2, seed=0, starts=[ThesisLookupTable(3).damping_at(50, 14).tolist()],
                      road="x"))
    row = final[(final.bank_angle_deg == 50) & (final.brake_pressure_bar == 14)].iloc[0]
    assert row["front_compression_nsmm"] == pytest.approx(again["front_compression_nsmm"], abs=1e-6)


def test_loader_names_a_binary_file(tmp_path):
    path = tmp_path / "binary.csv"
    path.write_bytes(b"\xff\xfe\x00\x01\x89PNG\x00")
    with pytest.raises(ValueError, match=r"binary\.csv"):
        load_lookup_csv(path)
