"""A trained policy folder as a damping controller, run by onnxruntime (no torch).

:class:`PolicyController` loads a verified policy folder (:mod:`ridegym.controllers.policy_format`) of any
kind (PPO from scratch, PPO on a law, a distilled clone) and acts at the card's control rate and
delay, building the card's features (:mod:`ridegym.envs.features`) from the raw base observations.
The registry, the benchmark, ``ridegym simulate --policy`` and the evaluations of training all
load policies through it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ridegym.controllers.policy_format import ONNX, PolicyFolder, numpy_actor, read_policy_folder
from ridegym.controllers.policy_graph import card_feature_recipe
from ridegym.envs.episodes import LAW_FIELDS
from ridegym.physics.actions import DampingRange, action_to_damping
from ridegym.physics.observation import observation_names

if TYPE_CHECKING:
    from ridegym.envs.features import ObservationFeatures

__all__ = ["PolicyController"]

_PROBE_SEED = 0
_PROBE_COUNT = 8


def _onnx_session(data: bytes):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.log_severity_level = 3
    return ort.InferenceSession(data, sess_options=options, providers=["CPUExecutionProvider"])


class PolicyController:
    """A trained policy as a damping controller (``reset`` / ``act`` -> N s/m), run by onnxruntime.

    Use :meth:`load` on a policy folder. The card's settings are exposed (``control_hz``,
    ``damper_delay_s``, ``delay_model``, ``observation``) so callers need not repeat them.
    """

    #: the name in :mod:`ridegym.controllers.registry` of an instance it made (None otherwise); errors about
    #: the policy's output name it
    registry_name: str | None = None

    def __init__(self, folder: PolicyFolder) -> None:
        from ridegym.controllers.policy_graph import check_onnx

        self.folder = folder
        self.card = folder.card
        self.settings: dict[str, Any] = dict(folder.card["settings"])
        self.damping_range: DampingRange = folder.damping_range
        self.observation: str = folder.observation_kind
        self.obs_dim = len(folder.card["observation"]["names"])
        self.base_dim = len(observation_names(self.observation))
        # the appended features (ridegym.envs.features), built from base observations
        self._features: ObservationFeatures | None = None
        where = str(folder.path / ONNX)
        check_onnx(folder.onnx_bytes, self.obs_dim, where)
        try:
            self._session = _onnx_session(folder.onnx_bytes)
        except Exception as exc:  # onnxruntime's own error types
            raise ValueError(f"{where} cannot be run: {exc}") from exc
        self._check_graph_matches_weights(where)

    @classmethod
    def load(cls, path: str | Path) -> PolicyController:
        """Load and verify a policy folder (hashes, formats, graph against weights).

        :raises ValueError: naming the file that is missing, unlisted, altered or malformed.
        """
        return cls(read_policy_folder(path))

    # the card's settings
    @property
    def control_hz(self) -> float:
        return self.settings["control_hz"]

    @property
    def physics_hz(self) -> float:
        return self.settings.get("physics_hz", 10_000)

    @property
    def damper_delay_s(self) -> float:
        return self.settings["damper_delay_s"]

    @property
    def delay_model(self) -> str:
        return self.settings.get("delay_model", "thesis")  # cards written before the setting: the thesis model

    @property
    def law_fields(self) -> dict[str, Any]:
        """What the policy's actions mean (``action_mode`` and its law's settings,
        :class:`ridegym.envs.episodes.EnvSettings`): ``{"action_mode": "damping"}`` for a policy whose
        actions are the damping; the evaluator runs a law-driving policy with its law inside the
        kernel, as trained (:func:`ridegym.envs.evaluation.kernel_plan`)."""
        mode = self.settings.get("action_mode", "damping")
        if mode == "damping":
            return {"action_mode": "damping"}
        return {k: self.settings[k] for k in LAW_FIELDS if k in self.settings}

    def _damping_policy(self, method: str) -> None:
        if self.settings.get("action_mode", "damping") != "damping":
            raise ValueError(f"this policy's actions set the {self.settings['inner_law']!r} law "
                             f"({self.settings['action_mode']}), not the damping: {method} has no meaning; "
                             "run it with ridegym.simulate or the benchmark, or use action()")

    @property
    def trained_settings(self) -> dict[str, Any]:
        """The settings the policy was trained at (control rate, physics rate, delay, delay model,
        observation, damping range): :func:`ridegym.simulate` runs it so unless told otherwise."""
        return dict(control_hz=self.control_hz, physics_hz=self.physics_hz, damper_delay_s=self.damper_delay_s,
                    delay_model=self.delay_model, observation=self.observation, damping_range=self.damping_range)

    def _check_graph_matches_weights(self, where: str) -> None:
        """The graph must compute the policy of ``weights.safetensors`` (a few fixed probe inputs;
        a shipped deployment copy has no weights: its graph is the artefact)."""
        if self.folder.weights is None:
            return
        norm = self.folder.normalisation
        rng = np.random.default_rng(_PROBE_SEED)
        std = np.sqrt(norm["obs_var"] + norm["epsilon"])
        probe = (norm["obs_mean"] + std * rng.normal(0.0, 1.5, (_PROBE_COUNT, self.obs_dim))).astype(np.float32)
        action, damping = self._run(probe)
        expected = numpy_actor(self.folder.weights, norm, self.folder.activation, probe)
        if not (np.allclose(action, expected, rtol=0.0, atol=1e-4)
                and np.allclose(damping, action_to_damping(action, self.damping_range), rtol=1e-6)):
            raise ValueError(f"{where} does not compute the policy held in weights.safetensors: refused")

    def _run(self, observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        action, damping = self._session.run(None, {"observation": observations})
        return action, damping

    def _checked(self, observations: np.ndarray) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float32)
        dims = (self.obs_dim,) if self.obs_dim == self.base_dim else (self.obs_dim, self.base_dim)
        if obs.ndim != 2 or obs.shape[1] not in dims:
            raise ValueError(f"observations must have shape (N, {' or '.join(map(str, dims))}), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("observation holds NaN or infinity")
        if obs.shape[1] != self.obs_dim:  # base observations: this policy appends its features itself
            obs = self._with_features(obs)
        return np.ascontiguousarray(obs)

    @property
    def feature_control_hz(self) -> float | None:
        """The rate at which this policy's appended features (history, preview) expect base
        observations [Hz]: its control rate; None for a policy without features."""
        s = self.settings
        return self.control_hz if (s.get("observation_history", 0) or s.get("wheelbase_preview", False)) else None

    def _with_features(self, base: np.ndarray) -> np.ndarray:
        """The features of the card's settings appended to base observations, one row per slot,
        kept across calls until :meth:`reset` (the history is the slot's own past).

        Each call with base observations is one control step of the slots: call once per step
        (``act``, ``act_batch`` or ``action``, not two of them on the same step), at
        :attr:`feature_control_hz`, with the same number of slots (another number restarts the
        history)."""
        if self._features is None or self._features.n != base.shape[0]:
            from ridegym.envs.features import ObservationFeatures

            s = self.settings
            recipe = card_feature_recipe(self.card)  # the card's wheelbase, else the thesis bike's
            assert recipe is not None  # a policy wider than its base observation has features
            wheelbase_m = recipe["preview"]["wheelbase_m"] if "preview" in recipe else 0.0
            self._features = ObservationFeatures(base.shape[0], self.base_dim, int(s.get("observation_history", 0)),
                                                 bool(s.get("wheelbase_preview", False)), self.control_hz, wheelbase_m)
        return self._features.observe(base).copy()

    def reset(self) -> None:
        """Forget the observation history (a policy with appended features); otherwise nothing."""
        self._features = None

    def action(self, observation: np.ndarray) -> np.ndarray:
        """The env action in [-1, 1] for one observation (d,) or a batch (N, d)."""
        obs = np.asarray(observation)
        action, _ = self._run(self._checked(obs.reshape(1, -1) if obs.ndim == 1 else obs))
        return action[0].astype(np.float64) if obs.ndim == 1 else action.astype(np.float64)

    def act(self, observation: np.ndarray) -> np.ndarray:
        """Damping (4,) [N s/m] for one observation (d,)."""
        self._damping_policy("act")
        obs = np.asarray(observation)
        if obs.ndim != 1:
            raise ValueError(f"act takes one observation ({self.obs_dim},), got shape {obs.shape}; use act_batch")
        return self._run(self._checked(obs.reshape(1, -1)))[1][0]

    def act_batch(self, observations: np.ndarray) -> np.ndarray:
        """Damping (N, 4) [N s/m] for observations (N, d), one graph call."""
        self._damping_policy("act_batch")
        return self._run(self._checked(observations))[1]
