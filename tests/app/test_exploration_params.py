"""Every ``parameters`` / ``exploration`` key reaches the leaves' ExplorationParams by name."""

from __future__ import annotations

import dataclasses
import math

import pytest
from annotated_types import Le

from app.config import ConfigError, Exploration, Parameters, load_config, validate_config
from app.runner import exploration_params
from behaviours.backends import ExplorationParams
from perception.splicing import SpliceTolerances

SECTIONS = {"parameters": Parameters, "exploration": Exploration}
KEYS = [(section, key) for section, model in SECTIONS.items() for key in model.model_fields]


def _changed(model, key: str):
    """A valid value of ``key`` other than its default."""
    info = model.model_fields[key]
    default = info.default
    if key == "mode":
        return "paper"
    if isinstance(default, list):
        return ["prediction"]
    upper = next((m.le for m in info.metadata if isinstance(m, Le)), None)
    if isinstance(default, int):
        return default - 1 if upper is not None and default + 1 > upper else default + 1
    return default * 0.5  # every float key is > 0: half its default stays in range


def _field(key: str) -> str:
    return key.removesuffix("_deg")


@pytest.mark.parametrize(("section", "key"), KEYS, ids=[f"{s}.{k}" for s, k in KEYS])
def test_each_configuration_key_reaches_its_field(section, key):
    value = _changed(SECTIONS[section], key)
    before = exploration_params(validate_config({}))
    after = exploration_params(validate_config({section: {key: value}}))
    expected = math.radians(value) if key.endswith("_deg") else value
    expected = tuple(expected) if isinstance(expected, list) else expected
    assert getattr(after, _field(key)) == expected != getattr(before, _field(key))
    others = [f.name for f in dataclasses.fields(ExplorationParams) if f.name != _field(key)]
    assert all(getattr(after, n) == getattr(before, n) for n in others)  # only that field


def test_every_field_has_a_key_and_the_defaults_are_the_codes():
    keys = {_field(k) for _, k in KEYS} | {"pad_pitch_m"}  # pad_pitch_m: tactile.pitch_m
    assert keys == {f.name for f in dataclasses.fields(ExplorationParams)}
    # neither the schema's defaults nor the shipped file change what the code's defaults do
    assert exploration_params(validate_config({})) == ExplorationParams()
    assert exploration_params(load_config(None)) == ExplorationParams()
    assert exploration_params(validate_config({"tactile": {"pitch_m": 0.005}})).pad_pitch_m == 0.005


def test_the_splicing_tolerances_are_todays_values_in_metres():
    t = exploration_params(load_config(None)).splice_tolerances
    assert t == SpliceTolerances()
    assert (t.probe_near_m, t.probe_back_m, t.min_gap_m, t.window_m, t.max_off_m) == (
        0.005,
        0.04,
        0.002,
        0.03,
        0.006,
    )
    cfg = validate_config({"exploration": {"splice_window_m": 0.05, "splice_max_off_m": 0.004}})
    t = exploration_params(cfg).splice_tolerances
    assert (t.window_m, t.max_off_m, t.probe_near_m) == (0.05, 0.004, 0.005)


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("splice_probe_near_m", 0.0, "greater than 0"),
        ("splice_probe_back_m", -0.01, "greater than 0"),
        ("splice_min_gap_m", 0.05, "less than or equal to 0.02"),
        ("splice_window_m", float("nan"), "finite number"),
        ("splice_max_off_m", float("inf"), "finite number"),
        ("splice_window_m", "wide", "valid number"),
    ],
)
def test_a_bad_splicing_tolerance_is_refused_naming_its_key(key, value, fragment):
    with pytest.raises(ConfigError, match=f"exploration.{key}") as err:
        validate_config({"exploration": {key: value}})
    assert fragment in str(err.value) and "\n" not in str(err.value).strip()


FLOAT_FIELDS = [f.name for f in dataclasses.fields(ExplorationParams) if f.type in ("float", float)]


@pytest.mark.parametrize("bad", [0.0, -0.001, float("nan"), float("inf"), "1"])
def test_every_length_and_angle_of_the_params_refuses_what_is_not_finite_and_positive(bad):
    assert len(FLOAT_FIELDS) == 41  # the seed's 7 and the tuning: none escapes the check
    for name in FLOAT_FIELDS:
        with pytest.raises(ValueError, match=f"ExplorationParams.{name} must be finite and > 0"):
            ExplorationParams(**{name: bad})
