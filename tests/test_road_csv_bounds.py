"""Road CSVs are bounded: distances beyond the longest possible ride are refused before any grid
is made, and a CSV that does not cover the ride is refused, naming the file and the distances."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ridegym
from ridegym.physics.roads import road_from_csv
from ridegym.physics.scenarios import MAX_DURATION_S, Scenario


def _csv(tmp_path: Path, text: str, name: str = "road.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("rows", ["0,0\n1e9,0\n", "-1e9,0\n0,0\n", "0,0\n1e300,0.1\n"])
def test_distance_beyond_the_longest_ride_is_refused(tmp_path: Path, rows: str):
    path = _csv(tmp_path, "distance_m,height_m\n" + rows, "huge.csv")
    assert path.stat().st_size < 40  # a tiny file that used to ask for hundreds of GiB
    with pytest.raises(ValueError, match=r"huge.csv: (first|last) distance_m .* beyond the longest possible ride"):
        road_from_csv(path)
    with pytest.raises(ValueError, match="huge.csv"):
        Scenario(road_csv=str(path), duration_s=1.0, speed_mps=20.0).build(1.4)


def test_the_longest_ride_is_allowed_by_the_cap(tmp_path: Path):
    from ridegym.physics.roads import _max_csv_distance_m

    assert _max_csv_distance_m() >= MAX_DURATION_S * 100.0 + 1.4


def test_csv_shorter_than_the_ride_is_refused(tmp_path: Path):
    path = _csv(tmp_path, "distance_m,height_m\n-5,0\n10,0.01\n", "short.csv")
    scenario = Scenario(name="csv", road_csv=str(path), duration_s=5.0, speed_mps=20.0)  # a 100 m ride
    with pytest.raises(ValueError, match=r"short.csv covers -5 to 10 m, the ride needs -1.4 to 100 m"):
        scenario.build(1.4)
    with pytest.raises(ValueError, match="short.csv covers"):
        ridegym.simulate(scenario, damping=[2500.0, 2500.0, 3000.0, 3000.0], record_trace=False)


def test_csv_starting_at_zero_misses_the_rear_wheel(tmp_path: Path):
    path = _csv(tmp_path, "distance_m,height_m\n0,0\n200,0\n", "from_zero.csv")
    with pytest.raises(ValueError, match=r"from_zero.csv covers 0 to 200 m, the ride needs -1.4 to"):
        Scenario(road_csv=str(path), duration_s=1.0, speed_mps=20.0).build(1.4)


def test_csv_covering_the_ride_loads(tmp_path: Path):
    x = np.linspace(-3.0, 25.0, 50)
    path = tmp_path / "ok.csv"
    path.write_text("distance_m,height_m\n" + "".join(f"{d},{0.001 * np.sin(d)}\n" for d in x))
    inputs = Scenario(road_csv=str(path), duration_s=1.0, speed_mps=20.0).build(1.4)
    assert inputs.road.start_m == pytest.approx(-3.0) and inputs.road.end_m == pytest.approx(25.0, abs=0.01)
