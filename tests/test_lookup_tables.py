"""Checks on the thesis tables transcribed into lookup_tables/.

Spot values below were read by hand from the thesis text; the consistency tests
use relations between tables that the thesis itself relies on (e.g. Appendix B is
Table 4-18 plus the accumulated changes of Table 4-19).
"""

import itertools

import numpy as np
import pandas as pd
import pytest
from ridegym.lookup_tables import TABLE_DIR

DAMP = ["front_compression_nsmm", "front_rebound_nsmm", "rear_compression_nsmm", "rear_rebound_nsmm"]
CHANGE = [c.replace("_nsmm", "_change_nsmm") for c in DAMP]
IDX = ["front_grip_index", "rear_grip_index", "heave_comfort_index", "pitch_comfort_index", "average_grip_index"]
RATIOS = ["front_rear_comp_ratio", "front_rear_rebound_ratio"]
ROADTAB = ["road", "damping_description", "damping_set"] + DAMP + IDX + RATIOS
SPEEDTAB = ["speed_increase_pct", "road", "damping_description"] + DAMP + IDX + RATIOS
BRAKETAB = ["brake_pressure_bar", "road", "damping_description", "damping_set"] + DAMP + IDX

# file -> (row count, columns in order)
EXPECTED = {
    "thesis_table_4_1.csv": (17, ["speed_increase_pct", "rise_time_s", "baseline_damping_nsmm", "baseline_grip_index",
                                  "initial_optimised_damping_nsmm", "initial_optimised_grip_index",
                                  "speed_optimised_damping_nsmm", "speed_optimised_grip_index"]),
    "thesis_table_4_2.csv": (4, ["damping_set", "damping_description", "damping_nsmm", "graph_colour", "grip_index"]),
    "thesis_table_4_4.csv": (17, ["rise_time_s", "front_compression_nsmm", "front_rebound_nsmm", "front_grip_index",
                                  "rear_grip_index", "heave_comfort_index", "pitch_comfort_index",
                                  "compression_rebound_ratio"]),
    "thesis_table_4_5_long.csv": (60 * 17, ["compression_rebound_ratio", "rise_time_s", "grip_index"]),
    "thesis_table_4_6_long.csv": (964, ["front_rear_damping_ratio", "rise_time_s", "grip_index"]),
    "thesis_table_4_7.csv": (40, ROADTAB),
    "thesis_table_4_8.csv": (50, ROADTAB),
    "thesis_table_4_9.csv": (17, SPEEDTAB),
    "thesis_table_4_10.csv": (17, SPEEDTAB),
    "thesis_table_4_11.csv": (2, BRAKETAB),
    "thesis_table_4_12.csv": (3, BRAKETAB),
    "thesis_table_4_13.csv": (4, BRAKETAB),
    "thesis_table_4_14.csv": (5, BRAKETAB),
    "thesis_table_4_15.csv": (4, BRAKETAB),
    "thesis_table_4_16.csv": (15, ["road", "brake_pressure_bar"] + DAMP + IDX),
    "thesis_table_4_17.csv": (15, ["road", "brake_pressure_bar"] + DAMP + IDX),
    "thesis_table_4_18.csv": (6, ["road", "bank_angle_deg"] + DAMP + IDX),
    "thesis_table_4_19.csv": (15, ["road", "brake_pressure_bar"] + CHANGE),
    "thesis_table_4_20.csv": (6, ["road", "bank_angle_deg", "delay_ms"] + DAMP + IDX),
    "thesis_table_4_21.csv": (6, ["road", "bank_angle_deg", "delay_ms", "brake_pressure_bar"] + DAMP + IDX),
    "thesis_table_4_23.csv": (5, ["bank_angle_deg"] + CHANGE),
    "thesis_appendix_b_no_delay.csv": (90, ["source_table", "road", "bank_angle_deg", "brake_pressure_bar"] + DAMP + IDX),
    "thesis_appendix_c_delay_sweep.csv": (26, ["road", "bank_angle_deg", "brake_pressure_bar", "delay_ms", "physics_hz"]
                                          + DAMP + IDX),
    "thesis_appendix_d_delay_3ms.csv": (90, ["source_table", "road", "bank_angle_deg", "brake_pressure_bar", "delay_ms"]
                                        + DAMP + IDX),
}
TEXT_COLUMNS = {"road", "damping_description", "damping_set", "graph_colour", "source_table"}

# (file, row selector, column, value as printed in the thesis)
SPOT = [
    ("thesis_table_4_1.csv", {"speed_increase_pct": 50}, "baseline_grip_index", 7.918674583),
    ("thesis_table_4_1.csv", {"speed_increase_pct": 50}, "speed_optimised_damping_nsmm", 4.251),
    ("thesis_table_4_1.csv", {"rise_time_s": 0.04}, "speed_optimised_grip_index", 5.580408289),
    ("thesis_table_4_2.csv", {"damping_set": "road_optimum"}, "damping_nsmm", 2.202602),
    ("thesis_table_4_2.csv", {"damping_set": "road_optimum"}, "grip_index", 3.107988265),
    ("thesis_table_4_2.csv", {"damping_set": "baseline"}, "grip_index", 3.072140406),
    ("thesis_table_4_4.csv", {"rise_time_s": 0.2}, "front_compression_nsmm", 8.5707),
    ("thesis_table_4_4.csv", {"rise_time_s": 0.2}, "compression_rebound_ratio", 1.415251305),
    ("thesis_table_4_4.csv", {"rise_time_s": 0.04}, "front_grip_index", 1.801918),
    ("thesis_table_4_5_long.csv", {"compression_rebound_ratio": 1, "rise_time_s": 0.2}, "grip_index", 7.70),
    ("thesis_table_4_5_long.csv", {"compression_rebound_ratio": 6, "rise_time_s": 0.04}, "grip_index", 1.35),
    ("thesis_table_4_5_long.csv", {"compression_rebound_ratio": 2.3, "rise_time_s": 0.19}, "grip_index", 5.03),
    ("thesis_table_4_6_long.csv", {"front_rear_damping_ratio": 1, "rise_time_s": 0.2}, "grip_index", 10.15),
    ("thesis_table_4_6_long.csv", {"front_rear_damping_ratio": 0.4, "rise_time_s": 0.05}, "grip_index", 0.76),
    ("thesis_table_4_6_long.csv", {"front_rear_damping_ratio": 5.6, "rise_time_s": 0.04}, "grip_index", 0.71),
    ("thesis_table_4_6_long.csv", {"front_rear_damping_ratio": 6, "rise_time_s": 0.05}, "grip_index", 0.91),
    ("thesis_table_4_7.csv", {"road": "road_3", "damping_set": "road_3_optimised"}, "average_grip_index", 1.6240),
    ("thesis_table_4_7.csv", {"road": "road_5", "damping_set": "road_5_optimised"}, "front_compression_nsmm", 7.1083),
    ("thesis_table_4_7.csv", {"road": "road_1", "damping_set": "base"}, "heave_comfort_index", 4.6790),
    ("thesis_table_4_8.csv", {"road": "road_4", "damping_set": "road_plus_step_4_optimised"}, "front_grip_index", 1.4381),
    ("thesis_table_4_8.csv", {"road": "road_4", "damping_set": "road_plus_step_4_optimised"}, "average_grip_index", 1.6099),
    ("thesis_table_4_8.csv", {"road": "road_1", "damping_set": "road_plus_step_5_optimised"}, "front_compression_nsmm", 7.0845),
    ("thesis_table_4_9.csv", {"speed_increase_pct": 50}, "rear_rebound_nsmm", 49.60),
    ("thesis_table_4_9.csv", {"speed_increase_pct": 93.75}, "rear_compression_nsmm", 7.509),
    ("thesis_table_4_9.csv", {"speed_increase_pct": 100}, "average_grip_index", 1.409),
    ("thesis_table_4_10.csv", {"speed_increase_pct": 100}, "average_grip_index", 1.408),
    ("thesis_table_4_10.csv", {"speed_increase_pct": 0}, "rear_compression_nsmm", 5.910),
    ("thesis_table_4_11.csv", {"damping_set": "base"}, "average_grip_index", 1.437),
    ("thesis_table_4_11.csv", {"damping_set": "brake_6_bar_optimised"}, "rear_rebound_nsmm", 5.23),
    ("thesis_table_4_12.csv", {"damping_set": "brake_8_bar_optimised"}, "front_compression_nsmm", 6.79),
    ("thesis_table_4_12.csv", {"damping_set": "brake_8_bar_optimised"}, "average_grip_index", 1.553),
    ("thesis_table_4_13.csv", {"damping_set": "brake_10_bar_optimised"}, "rear_compression_nsmm", 6.49),
    ("thesis_table_4_13.csv", {"damping_set": "brake_10_bar_optimised"}, "rear_rebound_nsmm", 5.03),
    ("thesis_table_4_14.csv", {"damping_set": "brake_12_bar_optimised"}, "front_compression_nsmm", 6.99),
    ("thesis_table_4_14.csv", {"damping_set": "brake_10_bar_optimised"}, "average_grip_index", 1.533),
    ("thesis_table_4_15.csv", {"brake_pressure_bar": 8}, "rear_compression_nsmm", 8.74),
    ("thesis_table_4_15.csv", {"brake_pressure_bar": 12}, "average_grip_index", 1.541),
    ("thesis_table_4_16.csv", {"brake_pressure_bar": 1}, "front_compression_nsmm", 7.485),
    ("thesis_table_4_16.csv", {"brake_pressure_bar": 14}, "average_grip_index", 1.611),
    ("thesis_table_4_17.csv", {"brake_pressure_bar": 4}, "front_compression_nsmm", 7.484),
    ("thesis_table_4_17.csv", {"brake_pressure_bar": 4}, "rear_rebound_nsmm", 0.500),
    ("thesis_table_4_17.csv", {"brake_pressure_bar": 0}, "rear_rebound_nsmm", 2.322),
    ("thesis_table_4_18.csv", {"bank_angle_deg": 50}, "average_grip_index", 1.754),
    ("thesis_table_4_18.csv", {"bank_angle_deg": 30}, "front_grip_index", 1.4865),
    ("thesis_table_4_19.csv", {"brake_pressure_bar": 4}, "rear_rebound_change_nsmm", -1.221),
    ("thesis_table_4_19.csv", {"brake_pressure_bar": 13}, "rear_compression_change_nsmm", 0.097),
    ("thesis_table_4_20.csv", {"bank_angle_deg": 50}, "rear_rebound_nsmm", 6.141),
    ("thesis_table_4_20.csv", {"bank_angle_deg": 0}, "front_grip_index", 1.8169),
    ("thesis_table_4_21.csv", {"bank_angle_deg": 40}, "brake_pressure_bar", 12),
    ("thesis_table_4_21.csv", {"bank_angle_deg": 20}, "rear_rebound_nsmm", 4.536),
    ("thesis_table_4_23.csv", {"bank_angle_deg": 50}, "rear_rebound_change_nsmm", -0.147),
    ("thesis_table_4_23.csv", {"bank_angle_deg": 10}, "front_compression_change_nsmm", -0.067),
    ("thesis_appendix_b_no_delay.csv", {"bank_angle_deg": 0, "brake_pressure_bar": 4}, "rear_rebound_nsmm", 3.104),
    ("thesis_appendix_b_no_delay.csv", {"bank_angle_deg": 50, "brake_pressure_bar": 14}, "average_grip_index", 1.734),
    ("thesis_appendix_b_no_delay.csv", {"bank_angle_deg": 30, "brake_pressure_bar": 6}, "front_compression_nsmm", 7.011),
    ("thesis_appendix_c_delay_sweep.csv", {"physics_hz": 1000, "delay_ms": 12}, "average_grip_index", 1.110),
    ("thesis_appendix_c_delay_sweep.csv", {"physics_hz": 10000, "delay_ms": 3}, "front_grip_index", 1.8163),
    ("thesis_appendix_c_delay_sweep.csv", {"physics_hz": 10000, "delay_ms": 0}, "front_compression_nsmm", 6.8343642),
    ("thesis_appendix_d_delay_3ms.csv", {"bank_angle_deg": 0, "brake_pressure_bar": 4}, "front_compression_nsmm", 7.742),
    ("thesis_appendix_d_delay_3ms.csv", {"bank_angle_deg": 50, "brake_pressure_bar": 14}, "average_grip_index", 2.010),
    ("thesis_appendix_d_delay_3ms.csv", {"bank_angle_deg": 30, "brake_pressure_bar": 9}, "rear_compression_nsmm", 5.546),
]


def load(name):
    return pd.read_csv(TABLE_DIR / name)


def select(df, selector):
    mask = pd.Series(True, index=df.index)
    for col, val in selector.items():
        if isinstance(val, str):
            mask &= df[col].astype(str) == val
        else:
            mask &= np.isclose(df[col].astype(float), float(val))
    return df[mask]


def parse_key(row_key, df):
    sel = {}
    for part in row_key.split(";"):
        col, val = part.split("=", 1)
        sel[col] = val if col in TEXT_COLUMNS else float(val)
    return sel


def corrected(name):
    """The table with corrections.csv applied (as controller code would)."""
    df = load(name)
    corr = load("corrections.csv")
    for _, c in corr[corr.file == name].iterrows():
        idx = select(df, parse_key(c.row_key, df)).index
        if c.column in TEXT_COLUMNS:
            df[c.column] = df[c.column].astype(object)
            df.loc[idx, c.column] = c.corrected
        else:
            df.loc[idx, c.column] = float(c.corrected)
    return df


def test_every_csv_is_covered():
    """Every thesis table file is checked here (tables regenerated on ridegym's model, ridegym_*.csv,
    are tested with their controller)."""
    present = {p.name for p in TABLE_DIR.glob("*.csv") if not p.name.startswith("ridegym_")}
    assert present == set(EXPECTED) | {"corrections.csv"}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_row_count_and_columns(name):
    rows, cols = EXPECTED[name]
    df = load(name)
    assert len(df) == rows
    assert list(df.columns) == cols


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_numeric_columns_are_numeric_and_complete(name):
    df = load(name)
    numeric = [c for c in df.columns if c not in TEXT_COLUMNS]
    assert numeric
    for col in numeric:
        assert pd.api.types.is_numeric_dtype(df[col]), col
        assert not df[col].isna().any(), col
    for col in TEXT_COLUMNS & set(df.columns):
        assert not df[col].isna().any(), col


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_values_plausible_after_corrections(name):
    df = corrected(name)
    for col in df.columns:
        if col.endswith("_nsmm") and "change" not in col:
            assert df[col].between(0.2, 30).all(), col
        if col.endswith("_grip_index") and "long" not in name:
            assert df[col].between(0.5, 20).all(), col
        if col.endswith("comfort_index"):
            assert df[col].between(3, 6).all(), col


@pytest.mark.parametrize("name,selector,column,value", SPOT)
def test_spot_values(name, selector, column, value):
    rows = select(load(name), selector)
    assert len(rows) == 1, selector
    assert rows[column].iloc[0] == pytest.approx(value, abs=1e-12)


def test_every_file_has_two_spot_values():
    counts = pd.Series([s[0] for s in SPOT]).value_counts()
    for name in EXPECTED:
        assert counts.get(name, 0) >= 2, name


@pytest.mark.parametrize("name", ["thesis_appendix_b_no_delay.csv", "thesis_appendix_d_delay_3ms.csv"])
def test_appendix_full_grid(name):
    df = load(name)
    cells = list(zip(df.bank_angle_deg, df.brake_pressure_bar))
    assert cells == list(itertools.product(range(0, 60, 10), range(15)))  # complete, unique, sorted
    expected_tables = {"thesis_appendix_b_no_delay.csv": ["7-1", "7-2", "7-3", "7-4", "7-5", "7-6"],
                       "thesis_appendix_d_delay_3ms.csv": ["7-8", "7-9", "7-10", "7-11", "7-12", "7-13"]}[name]
    for bank, table in zip(range(0, 60, 10), expected_tables):
        assert set(df[df.bank_angle_deg == bank].source_table) == {table}


def test_appendix_d_is_3ms_and_c_has_both_rates():
    assert set(load("thesis_appendix_d_delay_3ms.csv").delay_ms) == {3}
    c = load("thesis_appendix_c_delay_sweep.csv")
    for hz in (1000, 10000):
        assert sorted(c[c.physics_hz == hz].delay_ms) == list(range(13))


def test_corrections_refer_to_printed_values():
    corr = load("corrections.csv")
    assert list(corr.columns) == ["file", "row_key", "column", "printed", "corrected", "reason"]
    assert len(corr) == 65
    for _, c in corr.iterrows():
        assert c.file in EXPECTED, c.file
        df = load(c.file)
        assert c.column in df.columns, (c.file, c.column)
        rows = select(df, parse_key(c.row_key, df))
        assert len(rows) == 1, (c.file, c.row_key)
        held = rows[c.column].iloc[0]
        if c.column in TEXT_COLUMNS:
            assert held == c.printed
            assert c.corrected != c.printed
        else:
            assert float(held) == float(c.printed)
            assert float(c.corrected) != float(c.printed)
        assert isinstance(c.reason, str) and c.reason


def test_table_4_9_rebound_slip_corrected():
    df = corrected("thesis_table_4_9.csv")
    row = select(df, {"speed_increase_pct": 50})
    assert row.rear_rebound_nsmm.iloc[0] == pytest.approx(4.960)
    # with the correction the column averages are the ones the thesis prints under the table
    # (to within the rounding of the printed 3-decimal cells)
    assert df[DAMP].mean().tolist() == pytest.approx([6.738, 6.732, 5.190, 5.510], abs=1.5e-3)
    printed = load("thesis_table_4_9.csv")
    assert printed.rear_rebound_nsmm.mean() == pytest.approx(8.136, abs=1e-3)  # uncorrected: far off 5.510


def test_table_4_10_uses_table_4_9_averages_after_correction():
    df = corrected("thesis_table_4_10.csv")
    assert (df[DAMP].drop_duplicates().values.tolist()) == [[6.738, 6.732, 5.190, 5.510]]
    ratios = (df.rear_compression_nsmm / df.front_compression_nsmm).round(2)
    assert np.allclose(ratios, df.front_rear_comp_ratio)


def test_ratio_columns_match_damping_after_corrections():
    for name in ["thesis_table_4_7.csv", "thesis_table_4_8.csv", "thesis_table_4_9.csv", "thesis_table_4_10.csv"]:
        df = corrected(name)
        comp = (df.rear_compression_nsmm / df.front_compression_nsmm).round(2)
        reb = (df.rear_rebound_nsmm / df.front_rebound_nsmm).round(2)
        assert np.allclose(comp, df.front_rear_comp_ratio, atol=1e-9), name
        assert np.allclose(reb, df.front_rear_rebound_ratio, atol=1e-9), name


def test_average_grip_is_mean_of_front_and_rear():
    for name, (_, cols) in EXPECTED.items():
        if "average_grip_index" in cols:
            df = load(name)
            mean = (df.front_grip_index + df.rear_grip_index) / 2
            assert np.allclose(mean, df.average_grip_index, atol=1.1e-3), name


def test_table_4_19_is_step_change_of_table_4_17():
    t17, t19 = load("thesis_table_4_17.csv"), load("thesis_table_4_19.csv")
    step = t17[DAMP].diff().fillna(0.0).values
    assert np.allclose(step, t19[CHANGE].values, atol=1.5e-3)


def test_table_4_23_is_step_change_of_table_4_20():
    t20, t23 = load("thesis_table_4_20.csv"), load("thesis_table_4_23.csv")
    step = t20[DAMP].diff().values[1:]
    assert list(t23.bank_angle_deg) == [10, 20, 30, 40, 50]
    assert np.allclose(step, t23[CHANGE].values, atol=1.5e-3)


@pytest.mark.parametrize("base,grid", [("thesis_table_4_18.csv", "thesis_appendix_b_no_delay.csv"),
                                       ("thesis_table_4_20.csv", "thesis_appendix_d_delay_3ms.csv")])
def test_appendix_is_bank_optimum_plus_brake_changes(base, grid):
    b, g = load(base), load(grid)
    cum = np.cumsum(load("thesis_table_4_19.csv")[CHANGE].values, axis=0)
    for _, row in b.iterrows():
        sub = g[g.bank_angle_deg == row.bank_angle_deg].sort_values("brake_pressure_bar")
        predicted = row[DAMP].values.astype(float) + cum
        assert np.allclose(sub[DAMP].values, predicted, atol=2.5e-3)
        assert np.allclose(sub[sub.brake_pressure_bar == 0][DAMP + IDX].values[0],
                           row[DAMP + IDX].values.astype(float))


def test_table_4_21_rows_are_in_appendix_d():
    t21, d = load("thesis_table_4_21.csv"), load("thesis_appendix_d_delay_3ms.csv")
    m = t21.merge(d, on=["bank_angle_deg", "brake_pressure_bar"], suffixes=("", "_d"))
    assert len(m) == 6
    for col in DAMP + IDX:
        assert np.allclose(m[col], m[col + "_d"]), col


def test_table_4_6_missing_cells():
    df = load("thesis_table_4_6_long.csv")
    assert not (df.front_rear_damping_ratio < 0.35).any()  # ratios 0.1-0.3 print no values
    short = df.groupby("front_rear_damping_ratio").size()
    assert short[short < 17].index.round(1).tolist() == [0.4, 5.7, 5.8, 5.9, 6.0]
    assert set(df[df.front_rear_damping_ratio.isin([0.4, 5.7, 5.8, 5.9, 6.0])].rise_time_s) == set(
        df.rise_time_s.unique()) - {0.04}
