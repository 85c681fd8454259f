"""Invalid input is refused with a ValueError whose message names what is wrong.

Covers: vehicle parameters out of range, unknown scenario / study names (env, vector env,
simulate, make_scenario, study, reset options), bad road CSV files (through
``Scenario(road_csv=...).build`` and ``ridegym.physics.roads.road_from_csv`` and the env), a missing or
corrupt policy folder (``PolicyController.load``), settings that contradict each other (damper
delay against the physics step, control rate against the physics rate, the env's 50-1000 Hz
control range), NaN actions (raise, nothing advanced) and out-of-range actions (clipped),
lookup-table CSVs with missing columns or holes in the grid (``ridegym.controllers.lookup.load_lookup_csv``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import ridegym
from ridegym.physics.actions import DampingRange
from ridegym.physics.engine import RideEngine
from ridegym.physics.params import VehicleParams
from ridegym.physics.roads import road_from_csv
from ridegym.physics.scenarios import Scenario
from ridegym.physics.settings import RideSettings

ENV_ID = ridegym.ENV_ID
BASE = [2500.0, 3000.0, 2500.0, 3000.0]
SHORT = ridegym.make_scenario("random_road", duration_s=0.2)


def make_env(**kwargs):
    return gymnasium.make(ENV_ID, **kwargs)


def make_vec(n=2, **kwargs):
    return gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


# ---------------------------------------------------------------------------------- parameters
PARAM_CASES = [
    ("sprung_mass_kg", -160.0, "sprung_mass_kg must be > 0"),
    ("front_unsprung_mass_kg", 0.0, "front_unsprung_mass_kg must be > 0"),
    ("rear_spring_n_per_m", math.nan, "rear_spring_n_per_m must be finite"),
    ("front_tyre_stiffness_n_per_m", math.inf, "front_tyre_stiffness_n_per_m must be finite"),
    ("rear_tyre_damping_n_s_per_m", -1.0, "rear_tyre_damping_n_s_per_m must be >= 0"),
    ("bump_stop_damping_n_s_per_m", -5.0, "bump_stop_damping_n_s_per_m must be >= 0"),
    ("cog_height_m", "0.8", "cog_height_m must be a number"),
    ("gravity_m_per_s2", True, "gravity_m_per_s2 must be a number"),
    ("caster_angle_deg", 75.0, "caster_angle_deg must be in"),
    ("pitch_inertia_model", "sphere", "pitch_inertia_model must be one of"),
    ("bank_model", "lean", "bank_model must be one of"),
    ("brake_pad_friction", 2.0, "brake_pad_friction must be <= 1.5"),
    ("front_brake_discs", 0, "front_brake_discs must be an integer >= 1"),
    ("pad_faces_per_disc", 1.5, "pad_faces_per_disc must be an integer >= 1"),
    ("brake_piston_diameters_m", (), "brake_piston_diameters_m must be positive"),
    ("brake_piston_diameters_m", (0.027, -0.01), "brake_piston_diameters_m must be positive"),
    ("brake_pad_radial_depth_m", 0.2, "brake_pad_radial_depth_m must be smaller than the disc radius"),
    ("brake_pad_offset_m", 0.2, "brake_pad_offset_m leaves no effective brake radius"),
    ("sprung_mass_kg", 20.0, "sprung_mass_kg must exceed the sum of the unsprung masses"),
]


@pytest.mark.parametrize(("field", "value", "message"), PARAM_CASES,
                         ids=[f"{f}={v!r}" for f, v, _ in PARAM_CASES])
def test_parameter_out_of_range(field, value, message):
    with pytest.raises(ValueError, match=message):
        VehicleParams(**{field: value})
    with pytest.raises(ValueError, match=message):  # replace() validates too
        VehicleParams().replace(**{field: value})


@pytest.mark.parametrize("where", ["env", "vector", "simulate", "engine"])
def test_params_must_be_vehicle_params(where):
    bad = {"sprung_mass_kg": 160.0}
    with pytest.raises(ValueError, match="params must be a VehicleParams"):
        if where == "env":
            make_env(params=bad)
        elif where == "vector":
            make_vec(params=bad)
        elif where == "simulate":
            ridegym.simulate("step", damping=BASE, params=bad)
        else:
            RideEngine(1, params=bad)


# ---------------------------------------------------------------------------------- scenario names
@pytest.mark.parametrize("where", ["env", "vector", "reset_option", "simulate", "simulate_batch", "make_scenario"])
def test_unknown_scenario_name(where):
    with pytest.raises(ValueError, match=r"unknown scenario 'no_such_road'.*known: step"):
        if where == "env":
            make_env(scenario="no_such_road")
        elif where == "vector":
            make_vec(scenario="no_such_road")
        elif where == "reset_option":
            make_env(scenario="step").reset(seed=0, options={"scenario": "no_such_road"})
        elif where == "simulate":
            ridegym.simulate("no_such_road", damping=BASE)
        elif where == "simulate_batch":
            ridegym.simulate_batch("no_such_road", np.array([BASE]))
        else:
            ridegym.make_scenario("no_such_road")


def test_unknown_study_name():
    with pytest.raises(ValueError, match=r"unknown study 'step_swep'.*known: step_sweep"):
        ridegym.study("step_swep")


@pytest.mark.parametrize("spec", [42, None, ["step"], 3.5])
def test_scenario_of_the_wrong_kind(spec):
    with pytest.raises(ValueError, match="scenario must be a name, a Scenario or a TrainingSampler"):
        make_env(scenario=spec)


SCENARIO_FIELD_CASES = [
    ("duration_s", 0.0, "duration_s must be in"),
    ("duration_s", math.nan, "duration_s must be finite"),
    ("speed_mps", 0.5, "speed_mps must be in"),
    ("road_class", "Z", "road_class must be one of A-H"),
    ("road_seed", -1, "road_seed must be a non-negative integer"),
    ("step_height_m", 0.5, "step_height_m must be within"),
    ("brake_peak_bar", 25.0, "brake_peak_bar must be in"),
    ("bank_peak_deg", 70.0, "bank_peak_deg must be within"),
    ("bank_duration_s", 0.0, "bank_duration_s must be > 0"),
    ("brake_ramp_s", -0.1, "brake_ramp_s must be >= 0"),
]


@pytest.mark.parametrize(("field", "value", "message"), SCENARIO_FIELD_CASES,
                         ids=[f"{f}={v!r}" for f, v, _ in SCENARIO_FIELD_CASES])
def test_scenario_field_out_of_range(field, value, message):
    with pytest.raises(ValueError, match=message):
        ridegym.make_scenario("braking", **{field: value})


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"p_brake": 1.5}, "TrainingSampler.p_brake must be in"),
    ({"speed_range_mps": (40.0, 10.0)}, "TrainingSampler.speed_range_mps must be"),
    ({"split": "test"}, "TrainingSampler.split must be"),
    ({"road_classes": ()}, "TrainingSampler.road_classes must not be empty"),
    ({"bank_peak_range_deg": (10.0, 80.0)}, "bank_peak_deg must be within"),
])
def test_training_sampler_out_of_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ridegym.TrainingSampler(**kwargs)


# ---------------------------------------------------------------------------------- road CSVs
ROAD_CSV_CASES = [
    ("empty", "", "is empty"),
    ("blank-lines", "\n\n\n", "is empty"),
    ("header-only", "distance_m,height_m\n", "at least 2 rows"),
    ("text-height", "distance_m,height_m\n0.0,0.0\n1.0,bump\n2.0,0.0\n", "non-numeric height_m at data row 1"),
    ("text-distance", "distance_m,height_m\n0.0,0.0\nfar,0.0\n2.0,0.0\n", "non-numeric distance_m at data row 1"),
    ("decreasing", "distance_m,height_m\n0.0,0.0\n2.0,0.0\n1.0,0.0\n", "distance_m must strictly increase"),
    ("repeated", "distance_m,height_m\n0.0,0.0\n1.0,0.0\n1.0,0.1\n", "distance_m must strictly increase"),
    ("nan-height", "distance_m,height_m\n0.0,0.0\n1.0,nan\n2.0,0.0\n", "height_m is NaN or infinite"),
    ("blank-height", "distance_m,height_m\n0.0,0.0\n1.0,\n2.0,0.0\n", "height_m is NaN or infinite"),
    ("inf-height", "distance_m,height_m\n0.0,0.0\n1.0,inf\n2.0,0.0\n", "height_m is NaN or infinite"),
    ("nan-distance", "distance_m,height_m\n0.0,0.0\nnan,0.0\n2.0,0.0\n", "distance_m is NaN or infinite"),
    ("no-height-column", "distance_m,z_m\n0.0,0.0\n1.0,0.0\n", "has no column 'height_m'"),
    ("no-distance-column", "x_m,height_m\n0.0,0.0\n1.0,0.0\n", "has no column 'distance_m'"),
    ("semicolons", "distance_m;height_m\n0.0;0.0\n1.0;0.0\n", "has no column 'distance_m'"),
]


def _write(tmp_path: Path, text: str | bytes, name: str = "bad_road.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


@pytest.mark.parametrize(("case", "text", "message"), ROAD_CSV_CASES, ids=[c for c, _, _ in ROAD_CSV_CASES])
def test_bad_road_csv(tmp_path, case, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=message) as direct:
        road_from_csv(path)
    assert "bad_road.csv" in str(direct.value)
    with pytest.raises(ValueError, match=message) as built:
        Scenario(road_csv=str(path)).build(1.4)
    assert "bad_road.csv" in str(built.value)


def test_bad_road_csv_in_the_env_raises_at_reset(tmp_path):
    path = _write(tmp_path, ROAD_CSV_CASES[3][1])
    env = make_env(scenario=Scenario(name="csv", road_csv=str(path), duration_s=0.5))
    with pytest.raises(ValueError, match="bad_road.csv: non-numeric height_m"):
        env.reset(seed=0)


def test_missing_road_csv(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        Scenario(road_csv=str(tmp_path / "nowhere.csv")).build(1.4)
    with pytest.raises(ValueError, match="does not exist"):
        ridegym.simulate(Scenario(road_csv=str(tmp_path / "nowhere.csv")), damping=BASE)


def test_good_road_csv_still_loads(tmp_path):
    path = _write(tmp_path, "distance_m,height_m\n-5.0,0.0\n50.0,0.01\n120.0,0.0\n")
    result = ridegym.simulate(Scenario(road_csv=str(path), duration_s=1.0), damping=BASE, record_trace=False)
    assert result.metrics["failure"] == "" and np.isfinite(result.metrics["average_grip_index"])


@pytest.mark.parametrize("content", [b"distance_m,height_m\n0,0\n1,0,5,6\n2,0\n", b"\xff\xfe\x00\x01\x89PNG\x00"],
                         ids=["ragged", "binary"])
def test_malformed_road_csv_names_the_file(tmp_path, content):
    path = _write(tmp_path, content)
    with pytest.raises(ValueError) as info:
        road_from_csv(path)
    assert "bad_road.csv" in str(info.value)


# ---------------------------------------------------------------------------------- policy folder
SHIPPED_POLICY = Path(__file__).resolve().parent.parent / "agents" / "policies" / "ppo_delay3ms_command_seed0"
POLICY_FILES = ("card.json", "weights.safetensors", "normalisation.json", "policy.onnx", "eval.json")


@pytest.fixture(scope="module")
def policy_folder() -> Path:
    """A shipped policy folder (the layout train() writes; see ridegym.controllers.policy_format)."""
    return SHIPPED_POLICY


def _copy(src: Path, dst: Path, skip: str = "") -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for path in sorted(src.iterdir()):  # the card and every file it lists
        if path.is_file() and path.name != skip:
            (dst / path.name).write_bytes(path.read_bytes())
    return dst


def _relist(folder: Path) -> None:
    """Re-hash every file in the card, so a test reaches the check after the hashes."""
    from ridegym.controllers.policy_format import sha256

    card = json.loads((folder / "card.json").read_text())
    card["files"] = {name: sha256((folder / name).read_bytes()) for name in card["files"]}
    (folder / "card.json").write_text(json.dumps(card))


def test_valid_policy_folder_loads(policy_folder):
    from ridegym.controllers.policy import PolicyController

    ctrl = PolicyController.load(policy_folder)
    c = ctrl.act(np.zeros(16, np.float32))
    assert c.shape == (4,) and np.all((c >= 200.0) & (c <= 30_000.0))


def test_missing_policy_folder(tmp_path):
    from ridegym.controllers.policy import PolicyController

    with pytest.raises(ValueError, match="never_trained is not a folder"):
        PolicyController.load(tmp_path / "never_trained")


@pytest.mark.parametrize("missing", POLICY_FILES)
def test_policy_folder_missing_a_file(tmp_path, policy_folder, missing):
    from ridegym.controllers.policy import PolicyController

    folder = _copy(policy_folder, tmp_path / "p", skip=missing)
    with pytest.raises(ValueError, match=f"has no {missing}"):
        PolicyController.load(folder)


def _truncated(path: Path) -> bytes:
    data = path.read_bytes()
    return data[: len(data) // 2]


CORRUPT_CASES = [
    ("weights.safetensors", lambda f: b"not a tensor file", "weights.safetensors does not match its SHA-256"),
    ("weights.safetensors", lambda f: _truncated(f / "weights.safetensors"), "weights.safetensors does not match"),
    ("weights.safetensors", lambda f: b"", "weights.safetensors does not match"),
    ("normalisation.json", lambda f: b"{", "normalisation.json does not match"),
    ("policy.onnx", lambda f: _truncated(f / "policy.onnx"), "policy.onnx does not match"),
    ("card.json", lambda f: b"{", "card.json is not valid JSON"),
    ("card.json", lambda f: b"\xff\xfe", "card.json is not valid JSON"),
]


@pytest.mark.parametrize(("name", "content", "message"), CORRUPT_CASES,
                         ids=["weights-text", "weights-truncated", "weights-empty", "norm-truncated", "onnx-truncated",
                              "card-truncated", "card-binary"])
def test_corrupt_policy_file(tmp_path, policy_folder, name, content, message):
    from ridegym.controllers.policy import PolicyController

    folder = _copy(policy_folder, tmp_path / "p")
    (folder / name).write_bytes(content(policy_folder))
    with pytest.raises(ValueError, match=message):
        PolicyController.load(folder)


CORRUPT_AND_RELISTED = [
    ("weights.safetensors", b"not a tensor file", "weights.safetensors is corrupt"),
    ("normalisation.json", b"{", "normalisation.json is not valid JSON"),
    ("normalisation.json", b"7", "normalisation.json must be a JSON object"),
    ("normalisation.json", b'{"obs_mean": [0.0]}', "normalisation.json has no 'obs_var'"),
    ("policy.onnx", b"not a graph", "policy.onnx is not the graph ridegym builds"),
]


@pytest.mark.parametrize(("name", "content", "message"), CORRUPT_AND_RELISTED,
                         ids=["weights", "norm-json", "norm-not-object", "norm-missing-keys", "onnx"])
def test_corrupt_file_with_a_matching_hash(tmp_path, policy_folder, name, content, message):
    from ridegym.controllers.policy import PolicyController

    folder = _copy(policy_folder, tmp_path / "p")
    (folder / name).write_bytes(content)
    _relist(folder)
    with pytest.raises(ValueError, match=message):
        PolicyController.load(folder)


@pytest.mark.parametrize("card", [{}, [], {"damping_range": {"min_n_s_per_m": 200.0, "max_n_s_per_m": 30000.0}}],
                         ids=["empty-object", "list", "no-settings"])
def test_policy_card_missing_fields(tmp_path, policy_folder, card):
    from ridegym.controllers.policy import PolicyController

    folder = _copy(policy_folder, tmp_path / "p")
    (folder / "card.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="card.json"):
        PolicyController.load(folder)


def test_policy_stats_of_the_wrong_size(tmp_path, policy_folder):
    from ridegym.controllers.policy import PolicyController

    folder = _copy(policy_folder, tmp_path / "p")
    stats = {"obs_mean": [0.0] * 3, "obs_var": [1.0] * 3, "clip_obs": 10.0, "epsilon": 1e-8}
    (folder / "normalisation.json").write_text(json.dumps(stats))
    _relist(folder)
    with pytest.raises(ValueError, match="normalisation.json: obs_mean must be 16"):
        PolicyController.load(folder)


# ---------------------------------------------------------------------------------- settings
SETTINGS_CASES = [
    ({"damper_delay_s": 0.00005}, "shorter than the physics step"),
    ({"damper_delay_s": 0.0001, "physics_hz": 5_000}, "shorter than the physics step"),
    ({"damper_delay_s": 0.00015}, "must be a whole number of physics steps"),
    ({"damper_delay_s": 0.0031}, None),  # 31 steps at 10 kHz: valid
    ({"damper_delay_s": 0.0025, "physics_hz": 1_000}, "must be a whole number of physics steps"),
    ({"damper_delay_s": 0.1}, "damper_delay_s must be in"),
    ({"damper_delay_s": -0.003}, "damper_delay_s must be in"),
    ({"damper_delay_s": math.nan}, "damper_delay_s must be in"),
    ({"control_hz": 300}, "must divide physics_hz"),
    ({"control_hz": 400, "physics_hz": 1_000}, "must divide physics_hz"),
    ({"control_hz": 30}, "control_hz \\(30\\) must divide physics_hz"),
    ({"control_hz": 20_000}, "control_hz must be in \\[1, physics_hz"),
    ({"control_hz": 0}, "control_hz must be in \\[1, physics_hz"),
    ({"control_hz": -100}, "control_hz must be in \\[1, physics_hz"),
    ({"control_hz": math.nan}, "control_hz must be in \\[1, physics_hz"),
    ({"control_hz": "100"}, "control_hz must be in \\[1, physics_hz"),
    ({"delay_model": "magic"}, "delay_model must be one of"),
    ({"physics_hz": 500}, "physics_hz must be in"),
    ({"physics_hz": math.inf}, "physics_hz must be in"),
    ({"valve_lag_s": -0.01}, "valve_lag_s must be in"),
    ({"valve_lag_s": 1.0}, "valve_lag_s must be in"),
    ({"objective": "both"}, "objective must be one of"),
    ({"observation": "camera"}, "observation must be one of"),
    ({"comfort_weight": -1.0}, "comfort_weight must be a finite number >= 0"),
    ({"comfort_weight": math.inf}, "comfort_weight must be a finite number >= 0"),
    ({"initial_damping_n_s_per_m": (1.0, 2.0, 3.0)}, "initial_damping_n_s_per_m must be 4 positive numbers"),
    ({"initial_damping_n_s_per_m": (0.0, 2500.0, 2500.0, 2500.0)}, "initial_damping_n_s_per_m must be 4 positive"),
    ({"damping_range": (200.0, 30_000.0)}, "damping_range must be a DampingRange"),
    ({"bogus_setting": 1}, r"unknown setting\(s\) \['bogus_setting'\]"),
    ({"render_mode": "human"}, "render_mode must be None or 'rgb_array'"),
]


@pytest.mark.parametrize(("kwargs", "message"), SETTINGS_CASES, ids=[str(k) for k, _ in SETTINGS_CASES])
def test_env_settings(kwargs, message):
    if message is None:
        make_env(**kwargs).reset(seed=0)
        return
    if "render_mode" in kwargs:  # gymnasium.make would wrap 'human' in HumanRendering (and warn)
        from ridegym.envs.env import Motorcycle5DOFEnv

        with pytest.raises(ValueError, match=message):
            Motorcycle5DOFEnv(**kwargs)
        return
    with pytest.raises(ValueError, match=message):
        make_env(**kwargs)
    with pytest.raises(ValueError, match=message):
        make_vec(**kwargs)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"damper_delay_s": 0.00005}, "shorter than the physics step"),
    ({"damper_delay_s": 0.00015}, "must be a whole number of physics steps"),
    ({"control_hz": 300}, "must divide physics_hz"),
    ({"control_hz": 0}, "control_hz must be in"),
    ({"physics_hz": 100}, "physics_hz must be in"),
    ({"valve_lag_s": -1.0}, "valve_lag_s must be in"),
    ({"observation": "camera"}, "observation must be one of"),
])
def test_simulate_settings(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ridegym.simulate("step", damping=BASE, **kwargs)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({}, "give exactly one of damping= or controller="),
    ({"damping": BASE, "controller": object()}, "give exactly one of damping= or controller="),
    ({"damping": [2500.0, 3000.0, 2500.0]}, r"damping must have shape \(4,\)"),
    ({"damping": [2500.0, -1.0, 2500.0, 3000.0]}, "damping must be finite and >= 0"),
    ({"damping": [2500.0, math.nan, 2500.0, 3000.0]}, "damping must be finite and >= 0"),
])
def test_simulate_damping(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ridegym.simulate("step", **kwargs)


def test_controller_returning_nan_raises():
    class Broken:
        def reset(self):
            pass

        def act(self, observation):
            return np.array([np.nan, 1.0, 1.0, 1.0])

    with pytest.raises(ValueError, match="damping must be finite"):
        ridegym.simulate(SHORT, controller=Broken())


def test_unknown_reset_option():
    env = make_env(scenario="step")
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['seed'\]"):
        env.reset(options={"seed": 3})
    with pytest.raises(ValueError, match="initial_damping_n_s_per_m must be 4 positive numbers"):
        env.reset(options={"initial_damping_n_s_per_m": [1.0, 2.0]})


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"min_n_s_per_m": 0.0}, "min_n_s_per_m must be > 0"),
    ({"min_n_s_per_m": 500.0, "max_n_s_per_m": 400.0}, "max_n_s_per_m must be finite and > min_n_s_per_m"),
    ({"max_n_s_per_m": math.inf}, "max_n_s_per_m must be finite"),
    ({"mapping": "cubic"}, "mapping must be 'log' or 'linear'"),
])
def test_damping_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DampingRange(**kwargs)


def test_numpy_integer_settings_are_accepted():
    env = make_env(control_hz=np.int64(100), comfort_weight=np.int64(1))
    env.reset(seed=0)


# ---------------------------------------------------------------------------------- actions
def _rollout(env, actions):
    obs = [env.reset(seed=0)[0]]
    for a in actions:
        obs.append(env.step(a)[0])
    return np.array(obs)


def test_nan_action_raises_and_changes_nothing():
    a, b = make_env(scenario="braking"), make_env(scenario="braking")
    acts = np.random.default_rng(0).uniform(-1, 1, (30, 4)).astype(np.float32)
    a.reset(seed=0)
    b.reset(seed=0)
    for k in range(10):
        a.step(acts[k])
        b.step(acts[k])
    for bad in ([np.nan, 0, 0, 0], [0, 0, 0, np.nan], [np.nan] * 4):
        with pytest.raises(ValueError, match="NaN"):
            a.step(np.array(bad, np.float32))
    for k in range(10, 30):
        np.testing.assert_array_equal(a.step(acts[k])[0], b.step(acts[k])[0])


def test_nan_action_raises_in_the_vector_env():
    venv = make_vec(3)
    venv.reset(seed=0)
    bad = np.zeros((3, 4), np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        venv.step(bad)


@pytest.mark.parametrize(("wild", "edge"), [(5.0, 1.0), (-7.0, -1.0), (np.inf, 1.0), (-np.inf, -1.0), (1e30, 1.0)])
def test_out_of_range_actions_are_clipped(wild, edge):
    n = 25
    wild_run = _rollout(make_env(scenario="braking"), [np.full(4, wild, np.float32)] * n)
    edge_run = _rollout(make_env(scenario="braking"), [np.full(4, edge, np.float32)] * n)
    np.testing.assert_array_equal(wild_run, edge_run)
    expected = 30_000.0 if edge > 0 else 200.0
    np.testing.assert_allclose(wild_run[-1, 12:16], expected, rtol=1e-6)  # applied damping at the bound


def test_out_of_range_actions_are_clipped_in_the_vector_env():
    a, b = make_vec(2, scenario="braking"), make_vec(2, scenario="braking")
    a.reset(seed=0)
    b.reset(seed=0)
    wild = np.array([[9.0, -9.0, 3.0, -3.0], [np.inf, -np.inf, 1.5, -1.5]], np.float32)
    for _ in range(10):
        np.testing.assert_array_equal(a.step(wild)[0], b.step(np.clip(wild, -1, 1))[0])


@pytest.mark.parametrize("action", [np.zeros(3), np.zeros(5), np.array(["a", "b", "c", "d"])],
                         ids=["3-values", "5-values", "text"])
def test_action_of_the_wrong_shape_or_type(action):
    env = make_env(scenario="step")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


# found here before commit 4748706, which fixed it (reshape(-1) accepted a (2, 2) action)
def test_action_of_shape_2x2_is_refused():
    env = make_env(scenario="step")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must have shape \\(4,\\)"):
        env.step(np.zeros((2, 2), np.float32))


# ---------------------------------------------------------------------------------- lookup tables
def _load_lookup_csv():
    lookup = pytest.importorskip("ridegym.controllers.lookup")
    fn = getattr(lookup, "load_lookup_csv", None)
    if fn is None:
        pytest.skip("ridegym.controllers.lookup.load_lookup_csv does not exist yet (owned by another engineer)")
    return fn


LOOKUP_HEADER = ("bank_angle_deg,brake_pressure_bar,front_compression_nsmm,front_rebound_nsmm,"
                 "rear_compression_nsmm,rear_rebound_nsmm")


def _grid_rows(banks=(0, 10), brakes=(0, 1, 2)) -> list[str]:
    return [f"{b},{p},{2.5 + 0.1 * p},{3.0},{2.5},{3.0}" for b in banks for p in brakes]


def _lookup_csv(tmp_path: Path, rows: list[str], header: str = LOOKUP_HEADER) -> Path:
    path = tmp_path / "bad_table.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_good_lookup_csv_loads(tmp_path):
    load = _load_lookup_csv()
    grid = load(_lookup_csv(tmp_path, _grid_rows()))
    assert grid.damping_n_s_per_m.shape == (2, 3, 4)
    np.testing.assert_allclose(grid.damping_at(0, 2), [2700.0, 3000.0, 2500.0, 3000.0])


@pytest.mark.parametrize("column", ["bank_angle_deg", "brake_pressure_bar", "rear_rebound_nsmm", "front_compression_nsmm"])
def test_lookup_csv_missing_column(tmp_path, column):
    load = _load_lookup_csv()
    names = LOOKUP_HEADER.split(",")
    k = names.index(column)
    rows = [",".join(v for j, v in enumerate(r.split(",")) if j != k) for r in _grid_rows()]
    path = _lookup_csv(tmp_path, rows, ",".join(n for n in names if n != column))
    with pytest.raises(ValueError, match=rf"missing column\(s\) \['{column}'\]") as info:
        load(path)
    assert "bad_table.csv" in str(info.value)


def test_lookup_csv_hole_in_the_grid(tmp_path):
    load = _load_lookup_csv()
    rows = [r for r in _grid_rows() if not r.startswith("10,1,")]
    with pytest.raises(ValueError, match=r"hole in its grid.*bank_angle_deg=10, brake_pressure_bar=1") as info:
        load(_lookup_csv(tmp_path, rows))
    assert "bad_table.csv" in str(info.value)


@pytest.mark.parametrize(("case", "rows", "message"), [
    ("duplicate", _grid_rows() + ["10,2,1,1,1,1"], "appears twice"),
    ("blank-cell", ["0,0,2.5,3.0,,3.0"] + _grid_rows()[1:], "has no valid rear_compression_nsmm"),
    ("text-cell", ["0,0,soft,3.0,2.5,3.0"] + _grid_rows()[1:], "has no valid front_compression_nsmm"),
    ("nan-cell", ["0,0,2.5,nan,2.5,3.0"] + _grid_rows()[1:], "has no valid front_rebound_nsmm"),
    ("nan-bank", ["nan,0,2.5,3.0,2.5,3.0"] + _grid_rows()[1:], "has no valid bank_angle_deg"),
    ("negative", ["0,0,2.5,3.0,-2.5,3.0"] + _grid_rows()[1:], "negative rear_compression_nsmm"),
    ("negative-brake", [r.replace("10,2,", "10,-2,") for r in _grid_rows()], "brake_pressure_bar must be >= 0"),
    ("no-rows", [], "has no data rows"),
])
def test_lookup_csv_bad_cells(tmp_path, case, rows, message):
    load = _load_lookup_csv()
    with pytest.raises(ValueError, match=message) as info:
        load(_lookup_csv(tmp_path, rows))
    assert "bad_table.csv" in str(info.value)


def test_lookup_csv_empty_or_missing(tmp_path):
    load = _load_lookup_csv()
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(ValueError, match="empty.csv has no header row and no data"):
        load(empty)
    with pytest.raises(ValueError, match="does not exist"):
        load(tmp_path / "nowhere.csv")


# found here before 624a07b, which fixed it (read_text() let UnicodeDecodeError escape unnamed)
def test_lookup_csv_binary_file_names_the_file(tmp_path):
    load = _load_lookup_csv()
    path = tmp_path / "bad_table.csv"
    path.write_bytes(b"\xff\xfe\x00\x01\x89PNG\x00")
    with pytest.raises(ValueError) as info:
        load(path)
    assert "bad_table.csv" in str(info.value)


# ------------------------------------------------------------- no silent coercion, one-line errors
# (each case was accepted, coerced or raised a TypeError / OverflowError before ridegym.core.checks)
HUGE = 10**400  # an int no float can hold
COERCION_CASES = [
    ("params-bool", lambda: VehicleParams(caster_angle_deg=True), "caster_angle_deg must be a number"),
    ("params-text", lambda: VehicleParams(caster_angle_deg="20"), "caster_angle_deg must be a number"),
    ("params-overflow", lambda: VehicleParams(sprung_mass_kg=HUGE), "sprung_mass_kg must be finite"),
    ("params-bool-piston", lambda: VehicleParams(brake_piston_diameters_m=(True, 0.027)),
     "brake_piston_diameters_m must be positive numbers"),
    ("params-scalar-piston", lambda: VehicleParams(brake_piston_diameters_m=0.027),
     "brake_piston_diameters_m must be positive numbers"),
    ("settings-overflow", lambda: RideSettings(damper_delay_s=HUGE), "damper_delay_s must be in"),
    ("settings-text-damping", lambda: make_env(initial_damping_n_s_per_m=("2500", "3000", "2500", "3000")),
     "initial_damping_n_s_per_m must be 4 positive numbers"),
    ("settings-bool-damping", lambda: make_env(initial_damping_n_s_per_m=(True, 3000.0, 2500.0, 3000.0)),
     "initial_damping_n_s_per_m must be 4 positive numbers"),
    ("fixed-damping-text", lambda: ridegym.simulate(SHORT, damping=["2500", "3000", "2500", "3000"]),
     "damping: got list holding str '2500'"),
    ("fixed-damping-bool", lambda: ridegym.simulate(SHORT, damping=[True, 3000.0, 2500.0, 3000.0]),
     "damping: got list holding bool True"),
    ("scenario-text", lambda: Scenario(speed_mps="20"), "scenario 'custom': speed_mps must be a number"),
    ("scenario-bool", lambda: Scenario(speed_mps=True), "scenario 'custom': speed_mps must be a number"),
    ("scenario-bool-duration", lambda: Scenario(duration_s=True), "duration_s must be a number"),
    ("scenario-bool-seed", lambda: Scenario(road_seed=True), "road_seed must be a non-negative integer"),
    ("scenario-overflow", lambda: Scenario(step_time_s=HUGE), "step_time_s must be finite"),
    ("points-text", lambda: Scenario(brake_points=(("0", "1"), (1.0, 2.0))),
     "brake_points must be a sequence of .* numbers .* point 0"),
    ("points-bool", lambda: Scenario(bank_points=((0.0, True), (1.0, 2.0))),
     "bank_points must be a sequence of .* numbers .* point 0"),
    ("points-overflow", lambda: Scenario(speed_points=((0.0, 20.0), (HUGE, 20.0))), "speed_points point 1 must be finite"),
    ("sampler-bool", lambda: ridegym.TrainingSampler(p_brake=True), "TrainingSampler.p_brake must be in"),
    ("sampler-text", lambda: ridegym.TrainingSampler(brake_time_scale_range=("0.5", "1.5")),
     "TrainingSampler.brake_time_scale_range must be"),
    ("range-absurd", lambda: DampingRange(1e-300, 1e300), "min_n_s_per_m must be >= 1 N s/m"),
    ("range-absurd-max", lambda: DampingRange(200.0, 1e300), "max_n_s_per_m must be <= 1e\\+06 N s/m"),
    ("range-bool", lambda: DampingRange(True, 1000.0), "min_n_s_per_m must be > 0"),
    ("range-text", lambda: DampingRange("200", 30_000.0), "min_n_s_per_m must be > 0"),
    ("range-overflow", lambda: DampingRange(200.0, HUGE), "max_n_s_per_m must be finite"),
]


@pytest.mark.parametrize(("case", "build", "message"), COERCION_CASES, ids=[c for c, _, _ in COERCION_CASES])
def test_no_silent_coercion_of_numbers(case, build, message):
    with pytest.raises(ValueError, match=message) as info:
        build()
    assert "\n" not in str(info.value)


def test_numpy_scalars_are_accepted_where_floats_are():
    assert VehicleParams(sprung_mass_kg=np.float32(160.0), cog_height_m=np.float64(0.8),
                         front_brake_discs=np.int64(2), caster_angle_deg=np.int32(24)) == VehicleParams()
    assert Scenario(speed_mps=np.float32(20.0), road_seed=np.int64(0),
                    brake_points=((np.float64(0.0), np.int64(1)), (1, 2.0))) == Scenario(
                        speed_mps=20.0, brake_points=((0.0, 1.0), (1.0, 2.0)))
    assert DampingRange(np.float32(200.0), np.int64(30_000)) == DampingRange()
    assert RideSettings(control_hz=np.float32(100.0), physics_hz=np.int64(10_000)).substeps == 100


NOT_REAL_ACTIONS = {
    "text-array": np.array(["0.1"] * 4),
    "text-list": ["0.1", 0.0, 0.0, 0.0],
    "bool-array": np.ones(4, bool),
    "bool-list": [True, 0.0, 0.0, 0.0],
    "complex-array": np.full(4, 0.5j),
    "overflow-list": [HUGE, 0, 0, 0],
}


@pytest.mark.parametrize("case", sorted(NOT_REAL_ACTIONS))
def test_actions_that_are_not_real_numbers_are_refused(case):
    a, b = make_env(scenario="braking"), make_env(scenario="braking")
    a.reset(seed=0)
    b.reset(seed=0)
    with pytest.raises(ValueError, match="^action ") as info:
        a.step(NOT_REAL_ACTIONS[case])
    assert "\n" not in str(info.value)
    zero = np.zeros(4, np.float32)
    np.testing.assert_array_equal(a.step(zero)[0], b.step(zero)[0])  # the refused step advanced nothing
    venv = make_vec(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="^actions "):
        venv.step(np.stack([np.asarray(NOT_REAL_ACTIONS[case], dtype=object)] * 2))


def test_real_actions_of_any_precision_give_the_same_steps():
    acts = np.random.default_rng(1).uniform(-1.2, 1.2, (15, 4))
    ref = _rollout(make_env(scenario="braking"), acts.astype(np.float32))
    for form in (lambda x: x.astype(np.float32).astype(np.float64), lambda x: x.astype(np.float32).tolist(),
                 lambda x: [np.float32(v) for v in x]):
        np.testing.assert_array_equal(_rollout(make_env(scenario="braking"), [form(x) for x in acts]), ref)
    ints = [np.array([1, -1, 0, 1])] * 5
    np.testing.assert_array_equal(_rollout(make_env(scenario="braking"), ints),
                                  _rollout(make_env(scenario="braking"), [x.astype(np.float32) for x in ints]))


CSV_COERCION_CASES = [
    ("repeated-column", "distance_m,height_m,height_m\n0,0,0.1\n1,0,0.1\n2,0,0.1\n",
     "column 'height_m' appears more than once in the header"),
    ("boolean-column", "distance_m,height_m\n0,False\n1,True\n2,False\n", "non-numeric height_m at data row 0"),
    ("overflowing-integer", f"distance_m,height_m\n0,0\n1,{'9' * 400}\n2,0\n", "height_m is NaN or infinite at data row 1"),
]


@pytest.mark.parametrize(("case", "text", "message"), CSV_COERCION_CASES, ids=[c for c, _, _ in CSV_COERCION_CASES])
def test_road_csv_booleans_overflow_and_repeated_columns(tmp_path, case, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=message) as info:
        road_from_csv(path)
    assert "bad_road.csv" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize(("case", "header", "rows", "message"), [
    ("repeated-column", LOOKUP_HEADER + ",rear_rebound_nsmm", [r + ",9.0" for r in _grid_rows()],
     "column 'rear_rebound_nsmm' appears more than once in the header"),
    ("boolean-column", LOOKUP_HEADER, [r.rsplit(",", 1)[0] + ",True" for r in _grid_rows()],
     "data row 0 .* has no valid rear_rebound_nsmm: .*True"),
    ("overflowing-integer", LOOKUP_HEADER, [_grid_rows()[0].replace("0,0,", f"0,{'9' * 400},", 1)] + _grid_rows()[1:],
     "data row 0 has no valid brake_pressure_bar"),
])
def test_lookup_csv_booleans_overflow_and_repeated_columns(tmp_path, case, header, rows, message):
    load = _load_lookup_csv()
    with pytest.raises(ValueError, match=message) as info:
        load(_lookup_csv(tmp_path, rows, header))
    assert "bad_table.csv" in str(info.value) and "\n" not in str(info.value)


def test_a_folder_given_as_an_input_file_is_named_so(tmp_path):
    with pytest.raises(ValueError, match="road CSV .* is a folder, not a file"):
        road_from_csv(tmp_path)
    with pytest.raises(ValueError, match="inputs CSV .* is a folder, not a file"):
        Scenario(inputs_csv=str(tmp_path))
    with pytest.raises(ValueError, match="lookup table .* is a folder, not a file"):
        _load_lookup_csv()(tmp_path)


def test_law_settings_and_bikes_refuse_bools_and_accept_numpy_scalars():
    from ridegym.agents.delay_stability import QuarterCar

    from ridegym.controllers.semi_active import HybridSkyhookGroundhook
    from ridegym.physics.laws import law_row

    with pytest.raises(ValueError, match="gain_n_s_per_m, off_n_s_per_m"):
        law_row("skyhook", "on_off", (True, 2000.0), (500.0, 500.0), 0.5, 200.0, 30_000.0)
    with pytest.raises(ValueError, match="alpha must be in"):
        law_row("skyhook", "on_off", (2000.0, 2000.0), (500.0, 500.0), "0.5", 200.0, 30_000.0)
    with pytest.raises(ValueError, match="sprung_mass_kg must be a finite number"):
        QuarterCar(True, 18.0, 20_000.0, 400_000.0, 300.0)
    with pytest.raises(ValueError, match="alpha must be in"):
        HybridSkyhookGroundhook(alpha=True)
    # a bike given in numpy float32 runs like the same bike in Python floats
    bike32 = VehicleParams(sprung_mass_kg=np.float32(160.0), rear_spring_n_per_m=np.float32(100_000.0))
    assert bike32 == VehicleParams()
    short = ridegym.make_scenario("step", duration_s=0.2)
    assert ridegym.simulate(short, damping=BASE, params=bike32).metrics == ridegym.simulate(short, damping=BASE).metrics
    assert law_row("skyhook", "on_off", (np.float32(2000.0), 2000), (500.0, 500.0), np.float64(0.5), 200.0,
                   30_000.0)[1:].tolist() == law_row("skyhook", "on_off", (2000.0, 2000.0), (500.0, 500.0), 0.5, 200.0,
                                                    30_000.0)[1:].tolist()
