"""Command-line flags made from the settings dataclasses (ridegym.core.field_flags): a new setting
of EnvSettings is a flag of ``ridegym train`` / ``tune`` / ``scripts/distill.py`` and a field of
the training configurations with no edit of them."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, fields

import pytest
from ridegym.agents.distill import DistillConfig
from ridegym.agents.ppo import TrainConfig, card_settings
from ridegym.agents.train_cli import build_parser

from ridegym.core.field_flags import add_field_flags, field_docs, fields_dataclass, flag_fields, flag_values
from ridegym.envs.episodes import LAW_FIELDS, EnvSettings


@dataclass(frozen=True)
class _Extended(EnvSettings):
    """EnvSettings with two settings more, as a new one would be written.

    :param brake_share: front share of the braking force.
    :param grip_rule: how grip is measured.
    """

    FIELD_CHOICES = EnvSettings.FIELD_CHOICES | {"grip_rule": ("variance", "margin")}

    brake_share: float = 0.6
    grip_rule: str = "variance"


def _flags(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {a.dest: a for a in parser._actions}


def test_a_new_env_setting_is_a_flag_and_a_training_field_with_no_edit():
    parser = argparse.ArgumentParser()
    names = add_field_flags(parser, fields_dataclass("ExtendedTrain", _Extended))
    actions = _flags(parser)
    assert {"brake_share", "grip_rule", "control_hz", "wheelbase_preview"} <= set(names)
    assert actions["brake_share"].default == 0.6 and actions["brake_share"].help == "front share of the braking force."
    assert actions["grip_rule"].choices == ["variance", "margin"]
    args = parser.parse_args(["--brake-share", "0.7", "--grip-rule", "margin", "--wheelbase-preview"])
    config = fields_dataclass("ExtendedTrain", _Extended)(**flag_values(args, names))
    settings = card_settings(config)
    assert settings["brake_share"] == 0.7 and settings["grip_rule"] == "margin" and settings["wheelbase_preview"]
    assert _Extended(**settings).brake_share == 0.7  # the card's settings build the env
    with pytest.raises(SystemExit):
        parser.parse_args(["--grip-rule", "other"])


def test_every_env_setting_is_a_flag_of_train_tune_and_distill():
    from ridegym.agents import tune

    env = [f.name for f in flag_fields(EnvSettings)]
    train_flags, tune_flags = _flags(build_parser()), _flags(tune.build_parser())
    assert set(env) <= set(train_flags) and set(env) <= set(tune_flags)
    assert set(env) <= {f.name for f in fields(TrainConfig)}
    distilled = {f.name for f in fields(DistillConfig)}
    assert set(env) - distilled == {"scenario", "objective", "observation", *LAW_FIELDS} & set(env)
    for name in env:  # the env's defaults, its types, its choices, its help
        action, f = train_flags[name], EnvSettings.__dataclass_fields__[name]
        assert action.default == f.default and action.help
        if name in EnvSettings.FIELD_CHOICES:
            assert action.choices == list(EnvSettings.FIELD_CHOICES[name])
    assert train_flags["physics_hz"].type is float and train_flags["observation_history"].type is int
    assert isinstance(train_flags["wheelbase_preview"], argparse.BooleanOptionalAction)


def test_the_training_cards_settings_are_as_before():
    """The card's settings: the seven always, the others where they differ, the law's all in a law mode."""
    assert TrainConfig().env_settings() == {
        "scenario": "training", "damper_delay_s": 0.0, "delay_model": "command", "control_hz": 100,
        "physics_hz": 10_000, "objective": "average", "observation": "sensors"}
    law = TrainConfig(action_mode="law_residual", observation_history=2).env_settings()
    assert list(law)[-5:] == ["observation_history", "action_mode", "inner_law", "inner_law_hz", "residual_ratio"]
    assert DistillConfig(damper_delay_s=0.0).env_settings() == {
        "scenario": "training", "damper_delay_s": 0.0, "delay_model": "command", "control_hz": 100.0,
        "physics_hz": 10000, "objective": "average", "observation": "sensors", "observation_history": 3,
        "wheelbase_preview": True}


def test_field_docs_read_each_style():
    """The string under a field, a ``:param:`` of the docstring, a row of the module's table."""
    docs = field_docs(_Extended)
    assert docs["grip_rule"] == "how grip is measured."
    assert docs["objective"].startswith('"average", "front" or "rear"')  # EnvSettings's :param
    assert docs["physics_hz"].startswith("integration rate [Hz]") and "[1000, 200000]" in docs["physics_hz"]

    @dataclass
    class Args:
        widths: tuple[int, ...] = (64, 64)
        """hidden widths"""
        fast: bool = False
        """skip the slow part"""

    parser = argparse.ArgumentParser()
    names = add_field_flags(parser, Args)
    assert _flags(parser)["widths"].help == "hidden widths"
    assert flag_values(parser.parse_args(["--widths", "8", "4", "--fast"]), names) == {"widths": (8, 4), "fast": True}
