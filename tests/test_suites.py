"""Scenario suites (``ridegym.envs.suites``): the built-in benchmark families as a file, users' own
suites of named, parameterised, logged-ride, study and held-out entries, and their errors."""

from pathlib import Path

import numpy as np
import pytest
from ridegym.agents.benchmark_runs import BENCHMARK_SEED, BenchmarkConfig, benchmark_suite

from ridegym.envs.suites import BUILTIN_SUITE, load_suite, quick_selection
from ridegym.physics.scenarios import Scenario, TrainingSampler, make_scenario, study

LOG = "time_s,brake_pressure_bar,bank_angle_deg,speed_mps\n0.0,0.0,0.0,20.0\n0.5,6.0,10.0,18.0\n1.0,0.0,0.0,17.0\n"


def legacy_benchmark_suite(quick: bool = False, held_out_count: int = 32) -> list[tuple[str, Scenario]]:
    """ridegym.agents.benchmark_runs.benchmark_suite as it was written in code before the suite file."""
    rng = np.random.default_rng(8_608)
    sampler = TrainingSampler(split="held_out")
    families = {
        "step": study("step_sweep"),
        "random_roads": study("random_roads"),
        "braking": study("braking_sweep"),
        "banking": study("banking_sweep"),
        "bank_brake": study("bank_brake_grid"),
        "held_out": [sampler.sample(rng).replace(name=f"held_out_{i}") for i in range(held_out_count)],
    }
    out = []
    for family, scenarios in families.items():
        if quick:
            scenarios = [scenarios[0], scenarios[-1]]
        out += [(family, s) for s in scenarios]
    return out


def _same(a, b):
    assert [f for f, _ in a] == [f for f, _ in b]
    assert [s for _, s in a] == [s for _, s in b]  # dataclass equality: every compared field
    assert [s.tags for _, s in a] == [s.tags for _, s in b]


@pytest.mark.parametrize(("quick", "count"), [(False, 32), (True, 32), (False, 5), (True, 2)])
def test_builtin_suite_equals_the_former_list(quick, count):
    _same(benchmark_suite(quick=quick, held_out_count=count), legacy_benchmark_suite(quick, count))


def test_builtin_suite_defaults():
    _same(benchmark_suite(), legacy_benchmark_suite())
    _same(benchmark_suite(quick=True), legacy_benchmark_suite(quick=True))
    assert len(benchmark_suite()) == 17 + 6 + 15 + 6 + 90 + 32
    assert "seed: 8608" in BUILTIN_SUITE.read_text() and BENCHMARK_SEED == 8608
    assert BenchmarkConfig().suite is None


def _suite(tmp_path: Path, text: str, name: str = "suite.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_users_suite_of_every_kind(tmp_path):
    (tmp_path / "rides").mkdir()
    (tmp_path / "rides" / "lap3.csv").write_text(LOG)
    path = _suite(tmp_path, """
description: mine
families:
  mixed:
    - named: braking
      name: braking_6bar
      brake_peak_bar: 6
    - scenario: pulses
      road_class: C
      road_seed: 4
      duration_s: 2.0
      brake_points: [[0.0, 0.0], [0.1, 12.0], [0.2, 3.0], [0.3, 12.0], [0.4, 0.0]]
      tags: [pulsed]
    - log: rides/lap3.csv
      road_class: B
      road_seed: 2
  sweep:
    - study: random_roads
  held_out:
    - held_out: 3
      seed: 8608
      speed_range_mps: [15.0, 25.0]
""")
    suite = load_suite(path)
    assert [f for f, _ in suite] == ["mixed"] * 3 + ["sweep"] * 6 + ["held_out"] * 3
    named, pulses, logged = (s for _, s in suite[:3])
    assert named == make_scenario("braking", name="braking_6bar", brake_peak_bar=6.0)
    assert pulses == Scenario(name="pulses", road_class="C", road_seed=4, duration_s=2.0,
                              brake_points=((0, 0), (0.1, 12), (0.2, 3), (0.3, 12), (0.4, 0)))
    assert pulses.tags == ("pulsed",) and hash(pulses) == hash(pulses.replace())
    assert logged.name == "lap3" and logged.duration_s == 1.0
    assert Path(logged.inputs_csv) == tmp_path / "rides" / "lap3.csv"  # relative to the suite's folder
    assert [s for _, s in suite[3:9]] == study("random_roads")
    rng = np.random.default_rng(8608)
    sampler = TrainingSampler(split="held_out", speed_range_mps=(15.0, 25.0))
    assert [s for _, s in suite[9:]] == [sampler.sample(rng).replace(name=f"held_out_{i}") for i in range(3)]
    # the count may be replaced; quick keeps first and last (one for a family of one)
    assert len(load_suite(path, held_out_count=1)) == 3 + 6 + 1
    assert [s.name for _, s in quick_selection(load_suite(path, held_out_count=1))] == [
        "braking_6bar", "lap3", "road_1", "road_6", "held_out_0"]
    assert benchmark_suite(suite=path) == suite


def test_the_suite_runs_in_the_benchmark(tmp_path):
    from ridegym.agents.benchmark_runs import run_benchmark

    (tmp_path / "ride.csv").write_text(LOG)
    path = _suite(tmp_path, "families:\n  logged:\n    - log: ride.csv\n  short:\n"
                            "    - named: braking\n      duration_s: 0.5\n")
    df = run_benchmark(BenchmarkConfig(suite=str(path), delays_ms=(0,), control_rates_hz=(100,), workers=1,
                                       controllers=("passive_base",)), progress=False)
    assert sorted(zip(df.family, df.scenario)) == [("logged", "ride"), ("short", "braking")]
    assert np.all(np.isfinite(df.average_grip_index)) and set(df.failure.fillna("")) == {""}
    assert df.set_index("scenario").duration_s.to_dict() == pytest.approx({"ride": 1.0, "braking": 0.5})


BAD_SUITES = [
    ("not-yaml", "families: [unclosed", "not readable YAML"),
    ("no-families", "description: x\n", "must be a mapping with 'families'"),
    ("top-level-key", "families:\n  a:\n    - study: random_roads\nextra: 1\n", "unknown top-level key 'extra'"),
    ("empty-family", "families:\n  a: []\n", "family 'a': must list at least one entry"),
    ("two-kinds", "families:\n  a:\n    - study: random_roads\n      named: step\n", "family 'a', entry 0"),
    ("no-kind", "families:\n  a:\n    - brake_peak_bar: 3\n", "needs exactly one of"),
    ("unknown-key", "families:\n  a:\n    - study: random_roads\n    - named: braking\n      brake_peek_bar: 3\n",
     r"family 'a', entry 1 \(named: 'braking'\): unknown key 'brake_peek_bar'"),
    ("unknown-name", "families:\n  a:\n    - named: wheelie\n", r"entry 0 \(named: 'wheelie'\): unknown scenario"),
    ("unknown-study", "families:\n  a:\n    - study: nope\n", "unknown study"),
    ("study-with-keys", "families:\n  a:\n    - study: random_roads\n      road_seed: 3\n", "unknown key 'road_seed'"),
    ("bad-field", "families:\n  a:\n    - named: braking\n      brake_peak_bar: 30\n",
     r"entry 0 \(named: 'braking'\): scenario 'braking': brake_peak_bar must be in \[0, 20\]"),
    ("text-field", "families:\n  a:\n    - named: braking\n      speed_mps: fast\n", r"entry 0 \(named: 'braking'\)"),
    ("bad-points", "families:\n  a:\n    - scenario: x\n      brake_points: [[0, 0], [0, 5]]\n",
     "brake_points point 1: times must strictly increase"),
    ("missing-log", "families:\n  a:\n    - log: nowhere.csv\n", r"entry 0 \(log: 'nowhere.csv'\): inputs CSV .*does not exist"),
    ("no-seed", "families:\n  a:\n    - held_out: 3\n", "seed must be a non-negative integer"),
    ("bad-count", "families:\n  a:\n    - held_out: many\n      seed: 1\n", "the count must be an integer"),
    ("sampler-key", "families:\n  a:\n    - held_out: 3\n      seed: 1\n      split: train\n", "unknown key 'split'"),
    ("duplicate", "families:\n  a:\n    - named: braking\n    - named: braking\n      brake_peak_bar: 3\n",
     r"entry 1: scenario name 'braking' already used in this family \(entry 0\)"),
    ("python-tag", "families: !!python/object/apply:os.system ['echo hi']\n", "not readable YAML"),
    ("repeated-key", "families:\n  a:\n    - named: braking\n      speed_mps: 20\n      speed_mps: 30\n",
     r"key 'speed_mps' appears twice in one mapping \(line 4 and line 5\)"),
    ("repeated-family", "families:\n  a:\n    - named: step\n  a:\n    - named: braking\n", "key 'a' appears twice"),
    ("text-number", "families:\n  a:\n    - named: braking\n      speed_mps: '20'\n",
     "speed_mps must be a number \\(not a string or a bool\\)"),
    ("bool-number", "families:\n  a:\n    - named: braking\n      speed_mps: yes\n", "speed_mps must be a number"),
]


@pytest.mark.parametrize(("case", "text", "message"), BAD_SUITES, ids=[c for c, _, _ in BAD_SUITES])
def test_bad_suites_are_refused_with_the_entry_named(tmp_path, case, text, message):
    path = _suite(tmp_path, text, "bad_suite.yaml")
    with pytest.raises(ValueError, match=message) as info:
        load_suite(path)
    assert "bad_suite.yaml" in str(info.value) and "\n" not in str(info.value)


def test_missing_suite(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        benchmark_suite(suite=tmp_path / "nope.yaml")


def _laughs(levels: int) -> str:
    """A "billion laughs" suite: each level's list holds the previous one 8 times (8**levels items),
    anchored under ``description`` and used as a scenario's name."""
    lines = ["description:", '  l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"  l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 8)}]" for k in range(1, levels + 1)]
    return "\n".join(lines) + f"\nfamilies:\n  a:\n    - named: braking\n      name: *l{levels}\n"


def test_yaml_aliases_are_refused_before_they_expand(tmp_path):
    big = _suite(tmp_path, _laughs(6), "laughs.yaml")  # the former loader took 6.6 s on it (x6-8 per level)
    assert big.stat().st_size < 500
    with pytest.raises(ValueError, match=r"laughs\.yaml: YAML anchors and aliases .* are refused \(line 2\)"):
        load_suite(big)
    small = _suite(tmp_path, "description: &b braking\nfamilies:\n  a:\n    - named: *b\n", "alias.yaml")
    with pytest.raises(ValueError, match=r"alias\.yaml: YAML anchors and aliases"):  # even a harmless one
        load_suite(small)


def test_yaml_nesting_is_capped(tmp_path):
    from ridegym.envs.suites import MAX_SUITE_DEPTH

    deep = _suite(tmp_path, "families:\n  a:\n    - named: braking\n      brake_points: "
                  + "[" * 5000 + "]" * 5000 + "\n", "deep.yaml")
    with pytest.raises(ValueError, match=rf"deep\.yaml: YAML nested deeper than {MAX_SUITE_DEPTH} levels") as info:
        load_suite(deep)
    assert "\n" not in str(info.value)
