"""Inputs from a data log (``Scenario(inputs_csv=...)``, ``ridegym.physics.inputs_log``): the kernel is
driven by the logged brake, bank and speed, the road is sampled at the distance actually
travelled, and bad files are refused naming file, line and column."""

from pathlib import Path

import gymnasium
import numpy as np
import pytest

import ridegym
from ridegym.physics import dynamics as dyn
from ridegym.physics.engine import RideEngine
from ridegym.physics.inputs_log import read_inputs_log
from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import INPUT_DT_S, Scenario, distance_travelled_m, make_scenario

BASE = [2500.0, 3000.0, 2500.0, 3000.0]
HEADER = "time_s,brake_pressure_bar,bank_angle_deg,speed_mps"
PHYSICS_DT_S = 1e-4  # simulate()'s default physics rate, 10 kHz


def _falling_log(tmp_path: Path, name: str = "ride.csv", start_s: float = 12.3) -> tuple[Path, dict]:
    """A 100 Hz log of 4 s: speed 30 -> 15 m/s under a brake pulse, a bank manoeuvre; the
    logger's clock starts at ``start_s`` and an extra channel (rpm) comes first."""
    t = np.round(np.arange(401) * 0.01, 10)
    brake = np.interp(t, [0.0, 0.5, 0.8, 2.8, 3.4], [0.0, 0.0, 10.0, 10.0, 0.0])
    bank = 35.0 * np.sin(np.pi * t / 4.0) ** 2
    speed = np.interp(t, [0.0, 0.6, 3.4, 4.0], [30.0, 30.0, 15.0, 15.0])
    rows = [f"{9000 - 500 * k % 7},{start_s + tk:.2f},{b:.6f},{a:.6f},{v:.6f}"
            for k, (tk, b, a, v) in enumerate(zip(t, brake, bank, speed))]
    path = tmp_path / name
    path.write_text("rpm," + HEADER + "\n" + "\n".join(rows) + "\n")
    log = read_inputs_log(path)  # what the file holds, as read (6-digit values)
    return path, dict(t=log.time_s, brake=log.brake_pressure_bar, bank=log.bank_angle_deg, speed=log.speed_mps)


def test_the_log_is_read_shifted_to_zero_and_extra_columns_ignored(tmp_path):
    path, log = _falling_log(tmp_path)
    assert log["t"][0] == 0.0 and log["t"][-1] == pytest.approx(4.0, abs=1e-9)
    assert log["speed"][0] == 30.0 and log["speed"][-1] == 15.0
    scen = Scenario(name="ride", inputs_csv=str(path))
    assert scen.duration_s == pytest.approx(4.0, abs=1e-9)  # the log's span
    assert Scenario(inputs_csv=str(path), duration_s=2.5).duration_s == 2.5  # or shorter
    series = scen.build(1.4).series  # resampled linearly onto the input grid
    grid = np.arange(series.shape[0]) * INPUT_DT_S
    np.testing.assert_allclose(series[:, 2], np.interp(grid, log["t"], log["speed"]), atol=1e-12)
    np.testing.assert_allclose(series[:, 1], np.radians(np.interp(grid, log["t"], log["bank"])), atol=1e-12)
    np.testing.assert_allclose(series[:, 0], np.interp(grid, log["t"], log["brake"]), atol=1e-12)


def test_a_logged_ride_with_falling_speed_drives_the_kernel(tmp_path):
    path, log = _falling_log(tmp_path)
    scen = make_scenario("random_road", inputs_csv=str(path), name="falling")
    result = ridegym.simulate(scen, damping=BASE, record_trace=True)
    trace = result.trace
    assert result.metrics["failure"] == "" and len(trace) == round(scen.duration_s / PHYSICS_DT_S)
    t = trace.time_s.to_numpy()
    # the trace's inputs follow the log (linear between its samples)
    np.testing.assert_allclose(trace.speed_mps, np.interp(t, log["t"], log["speed"]), atol=1e-9)
    np.testing.assert_allclose(trace.bank_angle_deg, np.interp(t, log["t"], log["bank"]), atol=1e-9)
    np.testing.assert_allclose(trace.brake_pressure_bar, np.interp(t, log["t"], log["brake"]), atol=1e-9)
    assert trace.speed_mps.iloc[0] == 30.0 and trace.speed_mps.iloc[-1] == pytest.approx(15.0)
    assert trace.brake_pressure_bar.max() == pytest.approx(10.0)
    assert trace.bank_angle_deg.max() == pytest.approx(35.0, abs=1e-3)
    # distance: the integral of the logged speed (trapezoid of the piecewise-linear log, exact)
    integral_m = float(np.sum(0.5 * (log["speed"][1:] + log["speed"][:-1]) * np.diff(log["t"])))
    assert integral_m == pytest.approx(30.0 * 0.6 + 22.5 * 2.8 + 15.0 * 0.6, abs=1e-3)
    from_trace_m = float(trace.speed_mps.sum() * PHYSICS_DT_S)  # the kernel's x += speed dt
    assert abs(from_trace_m - integral_m) <= 30.0 * PHYSICS_DT_S  # within one substep's travel
    assert distance_travelled_m(scen.build(1.4).series[:, 2], INPUT_DT_S, scen.duration_s) == pytest.approx(
        integral_m, abs=1e-9)


def test_the_kernel_position_is_the_integral_of_speed_and_the_road_reaches_it(tmp_path):
    path, _ = _falling_log(tmp_path)
    scen = Scenario(name="falling", inputs_csv=str(path), road_class="B", road_seed=2)
    params = VehicleParams()
    inputs = scen.build(params.wheelbase_m)
    engine = RideEngine(1, params, 10_000, 100)
    engine.load(0, inputs, np.asarray(BASE))
    engine.advance(np.asarray(BASE)[None, :], substeps=round(scen.duration_s * 10_000))
    x_m = float(engine.state[0, dyn.S_X])
    integral_m = distance_travelled_m(inputs.series[:, 2], INPUT_DT_S, scen.duration_s)
    assert abs(x_m - integral_m) <= 30.0 * PHYSICS_DT_S
    assert inputs.road.end_m >= x_m + 1.0  # the road covers the distance travelled, plus margin
    assert inputs.road.end_m <= integral_m + 3.0  # and no more (not 30 m/s x 4 s = 120 m)
    assert inputs.road.start_m <= -params.wheelbase_m


def test_the_road_is_sampled_at_the_distance_travelled(tmp_path):
    """A step laid at step_time_s: the front wheel climbs it from then for step_rise_time_s,
    though the speed falls; the distances are those of the speed's integral."""
    path, log = _falling_log(tmp_path)
    scen = Scenario(name="stepped", inputs_csv=str(path), step_height_m=0.05, step_time_s=2.0, step_rise_time_s=0.3)
    trace = ridegym.simulate(scen, damping=BASE, record_trace=True).trace
    t, road = trace.time_s.to_numpy(), trace.road_front_m.to_numpy()
    rising = t[(road > 1e-9) & (road < 0.05 - 1e-9)]
    assert rising.min() == pytest.approx(2.0, abs=2 * PHYSICS_DT_S)
    assert rising.max() == pytest.approx(2.3, abs=2 * PHYSICS_DT_S)
    # the rear wheel meets it a wheelbase later: at the time the integral has grown by it
    wheelbase_m = VehicleParams().wheelbase_m
    x = np.concatenate([[0.0], np.cumsum(trace.speed_mps.to_numpy() * PHYSICS_DT_S)])[:-1]
    x_step = x[np.searchsorted(t, 2.0)]
    rear_start = t[np.argmax(trace.road_rear_m.to_numpy() > 1e-9)]
    assert rear_start == pytest.approx(t[np.searchsorted(x, x_step + wheelbase_m)], abs=2 * PHYSICS_DT_S)


def test_a_logged_scenario_is_frozen_hashable_and_equal_by_value(tmp_path):
    path, _ = _falling_log(tmp_path)
    a, b = Scenario(inputs_csv=str(path)), Scenario(inputs_csv=str(path))
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    with pytest.raises(AttributeError):
        a.inputs_csv = "other.csv"  # type: ignore[misc]
    assert a.replace(road_class="C").duration_s == a.duration_s


def test_the_env_runs_a_logged_ride(tmp_path):
    path, _ = _falling_log(tmp_path)
    env = gymnasium.make(ridegym.ENV_ID, scenario=Scenario(name="log", inputs_csv=str(path), duration_s=0.5))
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done, steps = terminated or truncated, steps + 1
    assert steps == 50  # 0.5 s at 100 Hz
    env.close()


def test_the_log_combines_with_no_breakpoint_programme(tmp_path):
    path, _ = _falling_log(tmp_path)
    with pytest.raises(ValueError, match="brake_points cannot be combined with inputs_csv"):
        Scenario(inputs_csv=str(path), brake_points=((0.0, 1.0),))
    with pytest.raises(ValueError, match=r"duration_s must not exceed the span of inputs_csv .*ride.csv \(4 s\)"):
        Scenario(inputs_csv=str(path), duration_s=5.0)


# ------------------------------------------------------------------------------ bad files
def _rows(*rows: str) -> str:
    return HEADER + "\n" + "\n".join(rows) + "\n"


GOOD = ("0.0,0.0,0.0,20.0", "0.5,1.0,5.0,20.0", "1.0,0.0,0.0,20.0")
BAD_LOGS = [
    ("empty", "", "is empty"),
    ("header-only", HEADER + "\n", "needs at least 2 rows"),
    ("one-row", _rows(GOOD[0]), "needs at least 2 rows"),
    ("no-speed-column", "time_s,brake_pressure_bar,bank_angle_deg\n0,0,0\n1,0,0\n", "has no column 'speed_mps'"),
    ("no-header", "0.0,0.0,0.0,20.0\n1.0,0.0,0.0,20.0\n", "has no column 'time_s'"),
    ("text-brake", _rows(GOOD[0], "0.5,hard,5.0,20.0", GOOD[2]),
     r"non-numeric brake_pressure_bar at data row 1 \(line 3, column 2\): 'hard'"),
    ("nan-bank", _rows(GOOD[0], "0.5,1.0,nan,20.0", GOOD[2]),
     r"bank_angle_deg is NaN or infinite at data row 1 \(line 3, column 3\)"),
    ("blank-speed", _rows(GOOD[0], GOOD[1], "1.0,0.0,0.0,"),
     r"speed_mps is NaN or infinite at data row 2 \(line 4, column 4\)"),
    ("inf-time", _rows(GOOD[0], "inf,1.0,5.0,20.0", GOOD[2]), r"time_s is NaN or infinite at data row 1 \(line 3, column 1\)"),
    ("decreasing-time", _rows(GOOD[0], GOOD[2], GOOD[1]),
     r"time_s must strictly increase at data row 2 \(line 4, column 1\)"),
    ("repeated-time", _rows(GOOD[0], GOOD[1], "0.5,0.0,0.0,20.0"), r"time_s must strictly increase at data row 2"),
    ("brake-high", _rows(GOOD[0], "0.5,20.5,5.0,20.0", GOOD[2]),
     r"brake_pressure_bar must be in \[0, 20\] \(got 20.5\) at data row 1 \(line 3, column 2\)"),
    ("brake-negative", _rows(GOOD[0], GOOD[1], "1.0,-0.1,0.0,20.0"), r"brake_pressure_bar must be in \[0, 20\]"),
    ("bank-high", _rows(GOOD[0], "0.5,1.0,-61.0,20.0", GOOD[2]),
     r"bank_angle_deg must be in \[-60, 60\] \(got -61.0\) at data row 1 \(line 3, column 3\)"),
    ("speed-low", _rows("0.0,0.0,0.0,0.5", GOOD[1], GOOD[2]),
     r"speed_mps must be in \[1, 100\] \(got 0.5\) at data row 0 \(line 2, column 4\)"),
    ("speed-high", _rows(GOOD[0], GOOD[1], "1.0,0.0,0.0,101.0"), r"speed_mps must be in \[1, 100\]"),
    ("too-short", _rows("0.0,0.0,0.0,20.0", "0.01,0.0,0.0,20.0"), r"spans 0.01 s; it must span 0.05 to 600 s"),
    ("too-long", _rows("0.0,0.0,0.0,20.0", "600.5,0.0,0.0,20.0"), "spans 600.5 s"),
    ("ragged", _rows(GOOD[0], "0.5,1.0,5.0,20.0,7,8", GOOD[2]), "not a readable CSV"),
    ("binary", b"\xff\xfe\x00\x01\x89PNG\x00", "inputs CSV"),
    ("repeated-column", "time_s,brake_pressure_bar,bank_angle_deg,speed_mps,speed_mps\n0,0,0,20,30\n1,0,0,20,30\n",
     "column 'speed_mps' appears more than once in the header"),
    ("boolean-column", _rows("0.0,False,0.0,20.0", "0.5,True,5.0,20.0", "1.0,False,0.0,20.0"),
     r"non-numeric brake_pressure_bar at data row 0 \(line 2, column 2\)"),
    ("overflowing-integer", _rows("0.0,0.0,0,20.0", f"0.5,1.0,{'9' * 400},20.0", "1.0,0.0,0,20.0"),  # (an int column)
     r"bank_angle_deg is NaN or infinite at data row 1 \(line 3, column 3\)"),
]


@pytest.mark.parametrize(("case", "text", "message"), BAD_LOGS, ids=[c for c, _, _ in BAD_LOGS])
def test_bad_logs_are_refused_naming_file_line_and_column(tmp_path, case, text, message):
    path = tmp_path / "bad_log.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ValueError, match=message) as direct:
        read_inputs_log(path)
    assert "bad_log.csv" in str(direct.value)
    with pytest.raises(ValueError, match=message) as built:  # at construction, not at the first reset
        Scenario(inputs_csv=str(path))
    assert "bad_log.csv" in str(built.value)


def test_line_numbers_count_blank_lines_and_the_shifted_clock(tmp_path):
    path = tmp_path / "gappy.csv"
    path.write_text(HEADER + "\n\n100.0,0,0,20\n   \n100.5,0,0,20\n\n101.0,0,0,200\n")
    with pytest.raises(ValueError, match=r"speed_mps must be in \[1, 100\] \(got 200.0\) at data row 2 \(line 7, column 4\)"):
        read_inputs_log(path)


def test_missing_and_oversized_logs(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="inputs CSV .*nowhere.csv does not exist"):
        Scenario(inputs_csv=str(tmp_path / "nowhere.csv"))
    path = tmp_path / "long.csv"
    path.write_text(_rows(*GOOD))
    import ridegym.physics.inputs_log as inputs_log

    monkeypatch.setattr(inputs_log, "MAX_LOG_ROWS", 2)
    with pytest.raises(ValueError, match="long.csv has 3 rows, more than 2"):
        read_inputs_log(path)
    monkeypatch.setattr(inputs_log, "MAX_LOG_BYTES", 10)
    with pytest.raises(ValueError, match=r"long.csv is \d+ bytes, over the cap of 10 bytes: refused"):
        read_inputs_log(path)


def test_road_csv_messages_now_name_the_line_too(tmp_path):
    from ridegym.physics.roads import road_from_csv

    path = tmp_path / "road.csv"
    path.write_text("distance_m,height_m\n0.0,0.0\n1.0,bump\n")
    with pytest.raises(ValueError, match=r"road.csv: non-numeric height_m at data row 1 \(line 3, column 2\): 'bump'"):
        road_from_csv(path)


def test_a_changed_log_is_read_again(tmp_path):
    path = tmp_path / "ride.csv"
    path.write_text(_rows(*GOOD))
    assert Scenario(inputs_csv=str(path)).duration_s == 1.0
    path.write_text(_rows(*GOOD, "2.0,0.0,0.0,20.0"))  # a longer file (new size): read afresh
    assert Scenario(inputs_csv=str(path)).duration_s == 2.0
