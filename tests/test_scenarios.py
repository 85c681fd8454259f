"""Scenarios: the thesis's studies (docs/MODEL.md section 9) as named, validated programmes."""

import math

import numpy as np
import pytest

import ridegym
from ridegym.physics.scenarios import (
    BANK_PEAKS_DEG,
    BRAKE_PEAKS_BAR,
    INPUT_DT_S,
    SCENARIO_NAMES,
    STEP_RISE_TIMES_S,
    Scenario,
    TrainingSampler,
    make_scenario,
    resolve_scenario,
    study,
)

NAMED = ("step", "random_road", "road_step", "braking", "banking", "trail_braking")


# ----------------------------------------------------------------------------- named scenarios
def test_named_scenarios_exist():
    assert set(NAMED) <= set(SCENARIO_NAMES)
    for name in NAMED:
        scen = make_scenario(name)
        assert scen.name == name
        inputs = scen.build(1.4)
        assert inputs.duration_s == scen.duration_s
        assert inputs.series.shape == (int(math.ceil(scen.duration_s / INPUT_DT_S)) + 2, 3)
        # the road covers both wheels for the whole run
        assert inputs.road.start_m <= -1.4
        assert inputs.road.end_m >= scen.speed_mps * scen.duration_s


def test_named_scenario_settings():
    step = make_scenario("step")
    assert (step.step_height_m, step.step_rise_time_s, step.road_class, step.duration_s) == (0.1, 0.2, None, 5.0)
    road = make_scenario("random_road")
    assert (road.road_class, road.road_seed, road.step_height_m) == ("B", 2, 0.0)
    road_step = make_scenario("road_step")
    assert (road_step.road_class, road_step.road_seed, road_step.step_height_m) == ("B", 2, 0.1)
    braking = make_scenario("braking")
    assert (braking.duration_s, braking.brake_peak_bar, braking.road_seed) == (3.5, 12.0, 2)
    assert make_scenario("banking").bank_peak_deg == 50.0
    trail = make_scenario("trail_braking")
    assert (trail.brake_peak_bar, trail.bank_peak_deg) == (12.0, 50.0)


def test_overrides_apply():
    scen = make_scenario("braking", brake_peak_bar=6.0, speed_mps=30.0)
    assert scen.brake_peak_bar == 6.0 and scen.speed_mps == 30.0 and scen.duration_s == 3.5
    assert scen.name == "braking" and make_scenario("braking", name="mine").name == "mine"


def test_road_step_is_random_road_plus_step():
    plain = make_scenario("random_road").build(1.4).road
    stepped = make_scenario("road_step").build(1.4).road
    x = np.linspace(-3.0, 100.0, 2001)
    step = 0.1 * np.clip((x - 2.0) / 4.0, 0.0, 1.0)  # 0.1 m over 4 m (0.2 s at 20 m/s) from 2 m
    np.testing.assert_allclose(stepped.height_at(x) - plain.height_at(x), step, atol=1e-12)


# ----------------------------------------------------------------------------- programmes
def test_braking_trapezoid():
    scen = make_scenario("braking")
    t = np.array([0.0, 0.375, 0.75, 1.0, 2.0, 2.75, 3.5, 3.6])
    # ramp 0.75 s to 12 bar, hold 1.25 s (to 2.0 s), release over 1.5 s (to 3.5 s)
    np.testing.assert_allclose(scen.brake_pressure_bar(t), [0.0, 6.0, 12.0, 12.0, 12.0, 6.0, 0.0, 0.0], atol=1e-12)
    series = scen.build(1.4).series
    grid = np.arange(series.shape[0]) * INPUT_DT_S
    assert series[:, 0].max() == pytest.approx(12.0)
    reached = grid[np.isclose(series[:, 0], 12.0)]
    assert reached.min() == pytest.approx(0.75) and reached.max() == pytest.approx(2.0)
    assert np.all(series[:, 1] == 0.0) and np.all(series[:, 2] == 20.0)


def test_brake_start_delays_the_trapezoid():
    scen = Scenario(brake_peak_bar=10.0, brake_start_s=0.5)
    np.testing.assert_allclose(scen.brake_pressure_bar(np.array([0.4, 0.5, 0.875, 1.25])), [0, 0, 5, 10], atol=1e-12)


def test_bank_peaks_at_2_5_s():
    scen = make_scenario("banking")
    series = scen.build(1.4).series
    grid = np.arange(series.shape[0]) * INPUT_DT_S
    assert grid[np.argmax(series[:, 1])] == pytest.approx(2.5)
    assert series[:, 1].max() == pytest.approx(math.radians(50.0), rel=1e-12)
    np.testing.assert_allclose(scen.bank_angle_rad(np.array([0.0, 1.25, 2.5, 3.75, 5.0])),
                               np.radians([0.0, 25.0, 50.0, 25.0, 0.0]), atol=1e-12)
    assert np.all(series[:, 0] == 0.0)


def test_trail_braking_overlaps_brake_and_bank():
    series = make_scenario("trail_braking").build(1.4).series
    both = (series[:, 0] > 1.0) & (series[:, 1] > math.radians(5.0))
    assert both.sum() * INPUT_DT_S > 1.0  # braking while banked for more than a second


# ----------------------------------------------------------------------------- studies
def test_study_settings():
    assert STEP_RISE_TIMES_S == tuple(round(0.2 - 0.01 * i, 2) for i in range(17))
    assert STEP_RISE_TIMES_S[0] == 0.2 and STEP_RISE_TIMES_S[-1] == 0.04 and len(STEP_RISE_TIMES_S) == 17
    assert BRAKE_PEAKS_BAR == tuple(float(i) for i in range(15))
    assert BANK_PEAKS_DEG == (0.0, 10.0, 20.0, 30.0, 40.0, 50.0)


@pytest.mark.parametrize(
    ("name", "length"),
    [("step_sweep", 17), ("road_step_sweep", 17), ("random_roads", 6), ("braking_sweep", 15),
     ("banking_sweep", 6), ("bank_brake_grid", 90)],
)
def test_study_lengths(name, length):
    scenarios = study(name)
    assert len(scenarios) == length
    assert len({s.name for s in scenarios}) == length  # distinct names


def test_study_contents():
    assert [s.step_rise_time_s for s in study("step_sweep")] == list(STEP_RISE_TIMES_S)
    assert [s.brake_peak_bar for s in study("braking_sweep")] == list(BRAKE_PEAKS_BAR)
    assert [s.bank_peak_deg for s in study("banking_sweep")] == list(BANK_PEAKS_DEG)
    grid = {(s.bank_peak_deg, s.brake_peak_bar) for s in study("bank_brake_grid")}
    assert grid == {(b, p) for b in BANK_PEAKS_DEG for p in BRAKE_PEAKS_BAR}
    assert [s.road_seed for s in study("random_roads")] == [1, 2, 3, 4, 5, 6]


def test_unknown_study_raises():
    with pytest.raises(ValueError, match="unknown study 'nope'"):
        study("nope")


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("duration_s", -1.0),
        ("duration_s", 0.0),
        ("duration_s", float("nan")),
        ("speed_mps", 0.0),
        ("speed_mps", -20.0),
        ("road_class", "Z"),
        ("road_class", "AB"),
        ("road_class", ""),
        ("road_seed", -1),
        ("step_height_m", 0.5),
        ("step_rise_time_s", 0.0),
        ("brake_peak_bar", -1.0),
        ("brake_peak_bar", 25.0),
        ("brake_ramp_s", -0.1),
        ("bank_peak_deg", 70.0),
        ("bank_duration_s", 0.0),
    ],
)
def test_invalid_setting_raises_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        Scenario(**{field: value})
    with pytest.raises(ValueError, match=field):
        make_scenario("braking", **{field: value})


def test_unknown_scenario_name():
    with pytest.raises(ValueError, match="unknown scenario 'nope'"):
        make_scenario("nope")
    with pytest.raises(ValueError, match="unknown scenario"):
        resolve_scenario("nope")
    with pytest.raises(ValueError, match="scenario"):
        resolve_scenario(42)


def test_resolve_scenario():
    assert resolve_scenario("braking") == make_scenario("braking")
    assert isinstance(resolve_scenario("training"), TrainingSampler)
    scen = Scenario(speed_mps=15.0)
    assert resolve_scenario(scen) is scen


# ----------------------------------------------------------------------------- training sampler
def test_training_sampler_is_reproducible():
    sampler = TrainingSampler()
    a = [sampler.sample(np.random.default_rng(123)) for _ in range(3)]
    b = [sampler.sample(np.random.default_rng(123)) for _ in range(3)]
    assert a[0] == a[1] == a[2] == b[0]
    rng1, rng2 = np.random.default_rng(9), np.random.default_rng(9)
    seq1 = [sampler.sample(rng1) for _ in range(20)]
    seq2 = [sampler.sample(rng2) for _ in range(20)]
    assert seq1 == seq2
    assert len({s.road_seed for s in seq1}) == 20  # and the draws vary
    assert sampler.sample(np.random.default_rng(1)) != sampler.sample(np.random.default_rng(2))
    # same seed, same simulation
    m1 = ridegym.simulate("training", damping=[2500, 3000, 2500, 3000], seed=4, record_trace=False).metrics
    m2 = ridegym.simulate("training", damping=[2500, 3000, 2500, 3000], seed=4, record_trace=False).metrics
    assert m1 == m2


def test_held_out_seeds_never_overlap_training():
    sampler = TrainingSampler()
    base = TrainingSampler.HELD_OUT_SEED_BASE
    rng = np.random.default_rng(0)
    train = [sampler.sample(rng) for _ in range(300)]
    held = [sampler.held_out(rng) for _ in range(300)]
    assert all(0 <= s.road_seed < base for s in train)
    assert all(base <= s.road_seed < 2 * base for s in held)
    split = [TrainingSampler(split="held_out").sample(rng) for _ in range(100)]
    assert all(s.road_seed >= base for s in split)


def test_training_sampler_ranges():
    sampler = TrainingSampler()
    rng = np.random.default_rng(5)
    draws = [sampler.sample(rng) for _ in range(300)]
    assert all(10.0 <= s.speed_mps <= 40.0 for s in draws)
    assert {s.road_class for s in draws} == {"A", "B", "C"}
    braked = [s for s in draws if s.brake_peak_bar > 0]
    banked = [s for s in draws if s.bank_peak_deg != 0]
    stepped = [s for s in draws if s.step_height_m != 0]
    assert 0.35 < len(braked) / 300 < 0.65 and 0.35 < len(banked) / 300 < 0.65 and 0.12 < len(stepped) / 300 < 0.38
    assert all(2.0 <= s.brake_peak_bar <= 14.0 for s in braked)
    assert all(10.0 <= abs(s.bank_peak_deg) <= 50.0 for s in banked)
    assert all(s.bank_start_s + s.bank_duration_s <= s.duration_s + 1e-3 for s in banked)


@pytest.mark.parametrize(
    ("field", "value"),
    [("p_brake", 1.5), ("p_bank", -0.1), ("speed_range_mps", (30.0, 10.0)), ("road_classes", ()),
     ("speed_range_mps", (0.2, 0.9)), ("split", "test")],
)
def test_training_sampler_rejects_bad_settings(field, value):
    with pytest.raises(ValueError):
        TrainingSampler(**{field: value})


def test_training_sampler_rejects_ranges_partly_outside_scenario_rules():
    with pytest.raises(ValueError, match="speed"):
        TrainingSampler(speed_range_mps=(0.0, 10.0))


# ----------------------------------------------------------------------------- shared inputs
def test_shared_inputs_are_built_once_read_only_and_equal_to_build():
    from ridegym.physics.scenarios import shared_inputs

    scen = make_scenario("trail_braking", road_seed=7, name="shared_once")
    first, again = shared_inputs(scen, 1.4), shared_inputs(make_scenario("trail_braking", road_seed=7,
                                                                        name="shared_once"), 1.4)
    assert again.road.heights_m is first.road.heights_m and again.series is first.series
    built = scen.build(1.4)
    np.testing.assert_array_equal(first.road.heights_m, built.road.heights_m)
    np.testing.assert_array_equal(first.series, built.series)
    np.testing.assert_array_equal(first.kernel_series(), built.kernel_series())
    for a in (first.road.heights_m, first.series, first.derived_series):
        assert not a.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 1.0
    assert first.kernel_series().flags.writeable  # a copy for the caller


def test_shared_inputs_are_keyed_on_the_whole_scenario_and_the_wheelbase():
    from ridegym.physics.scenarios import shared_inputs

    base = shared_inputs(make_scenario("random_road", name="keyed"), 1.4)
    for other in (shared_inputs(make_scenario("random_road", name="keyed", road_seed=3), 1.4),
                  shared_inputs(make_scenario("random_road", name="keyed", brake_peak_bar=1.0), 1.4),
                  shared_inputs(make_scenario("random_road", name="keyed"), 1.5)):
        assert other.series is not base.series
    assert shared_inputs(make_scenario("random_road", name="keyed"), 1.5).road.start_m == pytest.approx(-1.5 - 2.0)
    # equal scenarios with other tags share the arrays; each caller gets its own scenario back
    tagged = make_scenario("random_road", name="keyed", tags=("x",))
    got = shared_inputs(tagged, 1.4)
    assert got.series is base.series and got.scenario is tagged


def test_shared_inputs_are_bounded_by_bytes(monkeypatch):
    from ridegym.physics import scenarios

    store = scenarios._SharedInputs(max_bytes=1)
    monkeypatch.setattr(scenarios, "_SHARED", store)
    a = scenarios.shared_inputs(make_scenario("random_road", name="bounded_a"), 1.4)
    b = scenarios.shared_inputs(make_scenario("random_road", name="bounded_b"), 1.4)
    assert len(store) == 1 and (make_scenario("random_road", name="bounded_b"), 1.4) in store
    assert scenarios.shared_inputs(make_scenario("random_road", name="bounded_a"), 1.4).series is not a.series
    assert b.series.flags.writeable is False


def test_shared_inputs_rebuild_a_scenario_read_from_a_file(tmp_path):
    from ridegym.physics.scenarios import shared_inputs

    path = tmp_path / "road.csv"
    path.write_text("distance_m,height_m\n-10,0\n200,0.01\n")
    scen = Scenario(road_csv=str(path), duration_s=1.0, speed_mps=20.0)
    first = shared_inputs(scen, 1.4)
    path.write_text("distance_m,height_m\n-10,0\n200,0.02\n")
    assert shared_inputs(scen, 1.4).road.heights_m[-1] == pytest.approx(2 * first.road.heights_m[-1])
