"""A policy distilled from ``mpc_state``: behaviour cloning with DAgger rounds.

``mpc_state`` (:mod:`ridegym.agents.mpc`) plans on the kernel from the plant's state; it is far above the
classic laws (docs/BOUNDS.md) but costs seconds per episode and needs the model state. Here a
small network learns its decisions from what a bike's sensors give (the sensor observation, its
history and the wheelbase preview, :mod:`ridegym.envs.features`), at 100 Hz:

1. round 0: the MPC rides sampled scenarios (with ``bike_spread``, on bikes drawn around the
   thesis's: sprung mass, spring and tyre rates); every decision is recorded with the observation;
2. round ``r >= 1`` (DAgger): the policy fitted after round ``r - 1`` rides, the MPC, run beside
   it on the same plant, labels every state the policy visits; the data of all rounds are pooled;
3. each seed fits the network on the pool (seeded initialisation and batches; 10 % of the
   episodes held out, the weights of the best held-out loss kept) and is written as an ordinary
   policy folder (:mod:`ridegym.controllers.policy_format`: the ONNX graph, loaded by
   :class:`ridegym.controllers.policy.PolicyController`), with its held-out evaluation on the card.

The data of a round are written whole (``round<k>.npz``) beside ``config.json``; a rerun reuses
the rounds already made and refuses a folder made with other settings. The labels are actions
in [-1, 1] (the log map of the damping range), the policy's outputs likewise.
"""

from __future__ import annotations

import io
import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from ridegym.agents.ppo import CARD_SETTINGS, card_settings

from ridegym.core.field_flags import fields_dataclass
from ridegym.core.files import atomic_write_bytes
from ridegym.envs.episodes import LAW_FIELDS, EnvSettings
from ridegym.envs.features import ObservationFeatures
from ridegym.physics.actions import DampingRange, damping_to_action
from ridegym.physics.observation import observation_names
from ridegym.physics.params import VehicleParams
from ridegym.physics.scenarios import TrainingSampler
from ridegym.physics.settings import RideSettings

if TYPE_CHECKING:
    from ridegym.agents.mpc import SamplingMPC

    from ridegym.controllers.policy import PolicyController
    from ridegym.physics.engine import RideEngine

__all__ = ["DistillConfig", "DistillEnv", "FIXED_SETTINGS", "collect_round", "fit_policy", "distill"]

SENSOR_DIM = len(observation_names("sensors"))  # the sensors layout the clone observes


#: the env settings a distillation fixes (the clone observes the sensors, sets the damping, and
#: learns from the training sampler's scenarios for the average grip)
FIXED_SETTINGS = {"scenario": "training", "objective": "average", "observation": "sensors"}
#: the others, as fields: every EnvSettings field a command line can give but the law modes'
#: (the MPC labels damping) and the fixed ones, at a distillation's defaults
DistillEnv = fields_dataclass("DistillEnv", EnvSettings, exclude=(*FIXED_SETTINGS, *LAW_FIELDS), frozen=True,
                              defaults={"damper_delay_s": 0.003, "control_hz": 100.0, "observation_history": 3,
                                        "wheelbase_preview": True})


@dataclass(frozen=True)
class DistillConfig(DistillEnv):  # type: ignore[misc, valid-type]  # its env fields are made from EnvSettings's
    """Everything a distillation depends on (kept in ``config.json``; another run's folder is
    refused): the env's settings (the fields of :data:`DistillEnv` and :data:`FIXED_SETTINGS`)
    and the distillation's own."""

    out_dir: str = "runs/distill/mpc_state_3ms_command"
    """run folder (its config.json must match; another run's folder is refused)"""
    episodes_per_round: int = 60
    """episodes recorded in each round"""
    rounds: int = 3
    """round 0: the MPC rides; then DAgger rounds (the policy rides, the MPC labels)"""
    duration_s: float = 3.0
    """length of the sampled training scenarios [s]"""
    sampler_seed: int = 7
    """seed of the training scenario draws"""
    hidden: tuple[int, ...] = (256, 256)
    """hidden layer widths of the policy network"""
    epochs: int = 80
    """training epochs per round"""
    batch_size: int = 256
    """minibatch size"""
    learning_rate: float = 1e-3
    """AdamW learning rate"""
    weight_decay: float = 1e-4
    """AdamW weight decay"""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """seeds of the policies trained on the recorded data (one policy folder each)"""
    workers: int = 2
    """worker processes recording episodes"""
    n_eval_episodes: int = 16
    """held-out episodes of each policy's evaluation"""
    bike_spread: float = 0.3
    """s > 0: each episode's sprung mass, spring and tyre rates scaled by factors drawn in [1 - s, 1 + s] (0: the
    thesis's bike)"""
    mpc_changes: dict[str, Any] = field(default_factory=dict)
    """MPCSettings overrides (not a flag)"""

    def __getattr__(self, name: str) -> Any:
        if name in FIXED_SETTINGS:
            return FIXED_SETTINGS[name]
        raise AttributeError(name)

    def env_settings(self) -> dict[str, Any]:
        """The settings the policy runs at (its card's: :func:`ridegym.agents.ppo.card_settings`)."""
        return card_settings(self, CARD_SETTINGS + ("observation_history", "wheelbase_preview"))

    def ride_settings(self, params: VehicleParams) -> RideSettings:
        """The simulation settings of an episode on the bike ``params``."""
        return EnvSettings(**self.env_settings(), params=params).ride_settings()


class _Recorder:
    """Rides one episode: ``driver`` (the MPC, or a policy) acts; the MPC's decision at every
    step is the label; both see the same plant."""

    def __init__(self, mpc: SamplingMPC, policy: PolicyController | None) -> None:
        self.mpc, self.policy = mpc, policy
        self.observations: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []

    def reset(self) -> None:
        self.mpc.reset()
        if self.policy is not None:
            self.policy.reset()

    def attach_plant(self, engine: RideEngine, slot: int) -> None:
        self.mpc.attach_plant(engine, slot)

    def act(self, observation: np.ndarray) -> np.ndarray:
        label = self.mpc.act(observation)
        self.observations.append(np.asarray(observation, dtype=np.float32).copy())
        self.labels.append(damping_to_action(label))
        if self.policy is None:
            return label
        return self.policy.act_batch(np.asarray(observation, dtype=np.float32)[None, :])[0]


def _bike(config: DistillConfig, rng: np.random.Generator) -> VehicleParams:
    """The episode's bike: the thesis's, or with ``bike_spread`` s > 0 its sprung mass (rider and
    load) and its spring and tyre rates each scaled by a factor drawn in [1 - s, 1 + s]."""
    base = VehicleParams()
    s = config.bike_spread
    if s <= 0:
        return base
    f = lambda: float(rng.uniform(1.0 - s, 1.0 + s))  # noqa: E731
    fork = f()
    return replace(base, sprung_mass_kg=base.sprung_mass_kg * f(),
                   fork_spring_left_n_per_m=base.fork_spring_left_n_per_m * fork,
                   fork_spring_right_n_per_m=base.fork_spring_right_n_per_m * fork,
                   rear_spring_n_per_m=base.rear_spring_n_per_m * f(),
                   front_tyre_stiffness_n_per_m=base.front_tyre_stiffness_n_per_m * f(),
                   rear_tyre_stiffness_n_per_m=base.rear_tyre_stiffness_n_per_m * f())


def _episode(job: tuple[dict[str, Any], int, int, str | None]) -> tuple[np.ndarray, np.ndarray, float, float]:
    """One recorded episode: (observations (T, 16), labels (T, 4), the driver's average grip
    index, the bike's sprung mass [kg])."""
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from ridegym.agents.mpc import make_mpc

    from ridegym import simulate
    from ridegym.controllers.policy import PolicyController

    config_dict, round_index, k, policy_folder = job
    config = DistillConfig(**{**config_dict, "hidden": tuple(config_dict["hidden"]), "seeds": tuple(config_dict["seeds"])})
    rng = np.random.default_rng([config.sampler_seed, round_index, k])
    scenario = TrainingSampler(duration_s=config.duration_s).sample(rng)
    bike = _bike(config, rng)
    mpc = make_mpc("state", config.control_hz, **config.mpc_changes)
    policy = PolicyController.load(policy_folder) if policy_folder else None
    recorder = _Recorder(mpc, policy)
    result = simulate(scenario, controller=recorder, record_trace=False, settings=config.ride_settings(bike))
    grip = result.metrics["score"]  # the average grip index, 0 for a failed episode (ridegym.physics.metrics.episode_score)
    return np.array(recorder.observations), np.array(recorder.labels), grip, bike.sprung_mass_kg


def collect_round(config: DistillConfig, round_index: int, policy_folder: str | None) -> dict[str, np.ndarray]:
    """Record ``config.episodes_per_round`` episodes (the MPC drives in round 0, else the policy
    in ``policy_folder``), in parallel; arrays ``obs``, ``labels``, ``lengths``, ``grip``,
    ``sprung_mass_kg`` (per episode)."""
    from ridegym.agents.parallel import parallel_map

    jobs = [(asdict(config), round_index, k, policy_folder) for k in range(config.episodes_per_round)]
    results: list = [None] * len(jobs)
    for i, r in parallel_map(_episode, jobs, workers=config.workers, progress=False, start_method="forkserver",
                             desc=f"round {round_index}"):
        results[i] = r
    return {"obs": np.concatenate([r[0] for r in results]), "labels": np.concatenate([r[1] for r in results]),
            "lengths": np.array([len(r[0]) for r in results]), "grip": np.array([r[2] for r in results]),
            "sprung_mass_kg": np.array([r[3] for r in results])}


def _features(config: DistillConfig, obs: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The env's feature vectors of recorded episodes (each from its own start)."""
    wheelbase = VehicleParams().wheelbase_m
    out, start = [], 0
    for n in lengths:
        f = ObservationFeatures(1, SENSOR_DIM, config.observation_history, config.wheelbase_preview,
                                config.control_hz, wheelbase)
        out += [f.observe(o[None, :])[0].copy() for o in obs[start:start + n]]
        start += n
    return np.array(out, dtype=np.float32)


def fit_policy(config: DistillConfig, x: np.ndarray, y: np.ndarray, lengths: np.ndarray, seed: int
               ) -> tuple[dict[str, np.ndarray], dict[str, Any], dict[str, float]]:
    """Fit the network (seeded) on features ``x`` and labels ``y``; returns the weights in the
    policy format's layout (SB3's actor names), the normalisation and the losses."""
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    n_ep = len(lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    held = set(rng.permutation(n_ep)[: max(1, n_ep // 10)].tolist())
    is_val = np.zeros(len(x), dtype=bool)
    for e in held:
        is_val[starts[e]:starts[e] + lengths[e]] = True
    mean, var = x[~is_val].mean(0).astype(np.float64), x[~is_val].var(0).astype(np.float64)
    eps, clip = 1e-8, 10.0
    z = np.clip((x - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)
    layers, width = [], x.shape[1]
    for h in config.hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.Tanh()]
        width = h
    layers.append(torch.nn.Linear(width, 4))
    net = torch.nn.Sequential(*layers)
    opt = torch.optim.AdamW(net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    zt, yt = torch.from_numpy(z), torch.from_numpy(y.astype(np.float32))
    train_idx, val_idx = np.flatnonzero(~is_val), np.flatnonzero(is_val)

    def loss_of(idx: np.ndarray) -> torch.Tensor:
        return ((torch.clamp(net(zt[idx]), -1.0, 1.0) - yt[idx]) ** 2).mean()

    best, best_state = float("inf"), None
    for _ in range(config.epochs):
        for b in np.array_split(rng.permutation(train_idx), max(1, len(train_idx) // config.batch_size)):
            opt.zero_grad()
            loss = loss_of(b)
            loss.backward()
            opt.step()
        with torch.no_grad():
            v = float(loss_of(val_idx))
        if v < best:
            best, best_state = v, {k: t.detach().clone() for k, t in net.state_dict().items()}
    net.load_state_dict(best_state)
    weights: dict[str, np.ndarray] = {}
    linear = [m for m in net if isinstance(m, torch.nn.Linear)]
    for i, m in enumerate(linear[:-1]):
        weights[f"mlp_extractor.policy_net.{2 * i}.weight"] = m.weight.detach().numpy().astype(np.float32)
        weights[f"mlp_extractor.policy_net.{2 * i}.bias"] = m.bias.detach().numpy().astype(np.float32)
    weights["action_net.weight"] = linear[-1].weight.detach().numpy().astype(np.float32)
    weights["action_net.bias"] = linear[-1].bias.detach().numpy().astype(np.float32)
    norm = {"norm_obs": True, "obs_mean": mean.tolist(), "obs_var": var.tolist(), "clip_obs": clip, "epsilon": eps}
    with torch.no_grad():
        train_loss = float(loss_of(train_idx))
    return weights, norm, {"train_loss": train_loss, "held_out_loss": best}


def _write_policy(config: DistillConfig, folder: Path, weights: dict, norm: dict, seed: int, info: dict) -> dict:
    from ridegym.agents.ppo import _git_commit, evaluation_entry, held_out_scenarios  # noqa: PLC2701

    from ridegym.controllers.policy import PolicyController
    from ridegym.controllers.policy_format import policy_card_fields, write_policy_folder
    from ridegym.envs.evaluation import evaluate_controllers

    settings = config.env_settings()
    card = {"algo": "BC+DAgger from mpc_state", "git_commit": _git_commit(),
            **policy_card_fields(settings, DampingRange(), "tanh", {"pi": list(config.hidden), "vf": []}, norm),
            "seed": seed, "timesteps": int(info["samples"]), "n_envs": 0, "wall_time_s": round(info["wall_time_s"], 1),
            "hyperparams": {k: v for k, v in asdict(config).items() if k not in ("out_dir", "workers")},
            "evaluations": [], "distillation": info,
            "command": "python scripts/distill.py " + " ".join(
                f"--{k.replace('_', '-')} {v}" for k, v in asdict(config).items()
                if k in ("out_dir", "damper_delay_s", "delay_model", "bike_spread") or v != getattr(DistillConfig(), k))}
    write_policy_folder(folder, card, weights, norm)
    policy = PolicyController.load(folder)  # the evaluation runs the shipped graph
    results = evaluate_controllers(lambda: policy, held_out_scenarios(config.n_eval_episodes),
                                   EnvSettings(**policy.trained_settings))
    entry = {"timesteps": int(info["samples"]), "wall_time_s": round(info["wall_time_s"], 1)} | evaluation_entry(results)
    card["evaluations"] = [entry]
    eval_json = json.dumps({"history": [entry], "passed": {}}).encode()
    write_policy_folder(folder, card, weights, norm, {"eval.json": eval_json})
    return card


def _save_round(path: Path, data: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **data)  # type: ignore[arg-type]  # array names: the checker matches them against allow_pickle too
    atomic_write_bytes(path, buf.getvalue())


def _load_round(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as f:  # data, never code
        return {k: f[k] for k in f.files}


def distill(config: DistillConfig, log: Any = print) -> list[Path]:
    """Run (or resume) the distillation; returns the policy folders, ``<out_dir>/seed<k>``."""
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    identity = json.dumps(asdict(config), sort_keys=True, default=list)
    ident_path = out / "config.json"
    if ident_path.is_file() and ident_path.read_text() != identity:
        raise ValueError(f"{out} holds a distillation with other settings: use another --out-dir")
    atomic_write_bytes(ident_path, identity.encode())
    t0 = time.perf_counter()
    pool: list[dict[str, np.ndarray]] = []
    driver: str | None = None
    folders: list[Path] = []
    for r in range(config.rounds):
        path = out / f"round{r}.npz"
        if path.is_file():
            data = _load_round(path)
        else:
            data = collect_round(config, r, driver)
            _save_round(path, data)
        pool.append(data)
        log(f"round {r}: {len(data['lengths'])} episodes, driver mean grip {data['grip'].mean():.4f}"
            f" ({'mpc_state' if driver is None else 'policy of round ' + str(r - 1)})")
        obs = np.concatenate([d["obs"] for d in pool])
        labels = np.concatenate([d["labels"] for d in pool])
        lengths = np.concatenate([d["lengths"] for d in pool])
        x = _features(config, obs, lengths)
        last = r == config.rounds - 1
        seeds = config.seeds if last else config.seeds[:1]  # DAgger drives with seed 0's policy
        folders = []
        for seed in seeds:
            weights, norm, losses = fit_policy(config, x, labels, lengths, seed)
            folder = out / (f"seed{seed}" if last else f"round{r}_seed{seed}")
            info = {"rounds": r + 1, "samples": int(len(x)), "episodes": int(len(lengths)),
                    "wall_time_s": time.perf_counter() - t0, **losses}
            card = _write_policy(config, folder, weights, norm, seed, info)
            log(f"  seed {seed}: held-out loss {losses['held_out_loss']:.4f}, held-out grip "
                f"{card['evaluations'][0]['average_grip_index']:.4f} -> {folder}")
            folders.append(folder)
        driver = str(folders[0])
    return folders
