"""The sweep spec: which scenes, which modes, which arms (a grid, a random sample, ablations).

A spec is YAML, validated into typed models the way ``app/config.py`` validates a cell:
unknown keys, wrong types and out-of-range values raise :class:`SpecError` whose message
names the key path, e.g. ``ablation.yaml: scenes.random.count: unknown key``. Swept keys
are configuration keys (``section.field``, e.g. ``parameters.delta_y``); each value is
checked against the cell's own schema when the arms are planned.

Example::

    name: sensitivity
    scenes:
      builtin: [cs1_occluded, cs2_occluded]   # or "all"
      files: [my_scene.yaml]                  # relative to the spec's folder
      random: {first_seed: 1000, count: 30}   # robot.sim.random_scene.generate(seed)
    modes: [default]
    seeds: [0]                                # the simulator's seed per run
    grid:                                     # every combination is one arm
      parameters.delta_y: [0.005, 0.010, 0.020]
    sample:                                   # or: n seeded random draws
      n: 8
      seed: 1
      keys:
        parameters.theta_deg: {low: 5.0, high: 45.0}
        parameters.t_H: {choices: [0.0008, 0.0011]}
    ablation: all                             # or a list of idea names (default mode)
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from app.config import read_yaml

MAX_RUNS = 100_000  # runs one spec may plan (the README's studies plan 60 and 160)


class SpecError(ValueError):
    """A sweep spec that does not validate; the message names the key path."""


class _Strict(BaseModel):
    """Unknown keys refused, frozen, no NaN or infinity in any float (as the cell's schema)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RandomScenes(_Strict):
    """Seeded random scenes ``first_seed .. first_seed + count - 1``."""

    first_seed: int = 1000
    count: Annotated[int, Field(ge=0, le=100_000)] = 0


class Scenes(_Strict):
    builtin: Literal["all"] | list[str] = []
    files: list[str] = []
    random: RandomScenes = RandomScenes()


class Range(_Strict):
    """A uniform draw in ``[low, high]`` (an int when both ends are ints), or one of ``choices``."""

    low: int | float | None = None
    high: int | float | None = None
    choices: list[Any] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> Range:
        if self.choices is not None:
            if self.low is not None or self.high is not None:
                raise ValueError("give either low/high or choices, not both")
            if not self.choices:
                raise ValueError("choices must not be empty")
        elif self.low is None or self.high is None:
            raise ValueError("give low and high, or choices")
        elif not self.low <= self.high:
            raise ValueError(f"low ({self.low}) must not exceed high ({self.high})")
        return self


class Sample(_Strict):
    n: Annotated[int, Field(ge=1, le=100_000)]
    seed: int = 0
    keys: dict[str, Range]


def _key_ok(key: str) -> str:
    from app.config import CellConfig

    section, _, field = key.partition(".")
    model = CellConfig.model_fields.get(section)
    if not field or model is None:
        raise ValueError(
            f"{key!r} is not a configuration key (section.field, sections: "
            f"{', '.join(CellConfig.model_fields)})"
        )
    sub = model.annotation
    if field not in getattr(sub, "model_fields", {}):
        raise ValueError(f"{key!r}: {section} has no field {field!r}")
    return key


class SweepSpec(_Strict):
    name: str = "sweep"
    config: str | None = None  # cell YAML (relative to the spec's folder); default: sim cell
    scenes: Scenes
    modes: list[Literal["paper", "default"]] = ["paper", "default"]
    seeds: list[int | None] = [None]  # None: the configuration's sim.seed
    grid: dict[str, list[Any]] = {}
    sample: Sample | None = None
    ablation: Literal["all"] | list[str] = []
    baseline: bool = True  # the arm with no override (the reference of paired differences)

    @field_validator("grid")
    @classmethod
    def _grid_keys(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for key, values in v.items():
            _key_ok(key)
            if not values:
                raise ValueError(f"{key}: needs at least one value")
        return v

    @field_validator("sample")
    @classmethod
    def _sample_keys(cls, v: Sample | None) -> Sample | None:
        if v is not None:
            for key in v.keys:
                _key_ok(key)
        return v

    @field_validator("ablation")
    @classmethod
    def _ideas(cls, v: Literal["all"] | list[str]) -> Literal["all"] | list[str]:
        from behaviours.backends import IDEAS

        if v != "all":
            unknown = sorted(set(v) - set(IDEAS))
            if unknown:
                raise ValueError(f"unknown idea(s) {unknown}; known: {', '.join(IDEAS)}")
        return v

    @field_validator("modes")
    @classmethod
    def _modes(cls, v: list[str]) -> list[str]:
        if not v or len(set(v)) != len(v):
            raise ValueError("give each mode once, at least one")
        return v

    @model_validator(mode="after")
    def _something_to_run(self) -> SweepSpec:
        s = self.scenes
        if not (s.builtin or s.files or s.random.count):
            raise ValueError("scenes: name at least one scene (builtin, files or random)")
        if self.grid and self.sample is not None:
            raise ValueError("give a grid or a sample, not both")
        if self.ablation and "default" not in self.modes:
            raise ValueError("ablation switches off default-mode ideas: modes must hold default")
        runs = self.planned_runs()
        if runs > MAX_RUNS:
            raise ValueError(
                f"the spec plans {runs:,} runs (scenes x modes x seeds x arms); at most "
                f"{MAX_RUNS:,} are run by one sweep: split it, or shrink the grid or sample"
            )
        return self

    def planned_runs(self) -> int:
        """How many runs the spec plans (an upper bound: every arm in every mode), counted
        without building them, so a spec of millions is refused at once."""
        from behaviours.backends import IDEAS
        from robot.sim.scene import list_scenes

        s = self.scenes
        builtin = len(list_scenes()) if s.builtin == "all" else len(s.builtin)
        scenes = builtin + len(s.files) + s.random.count
        arms = int(self.baseline) + (self.sample.n if self.sample is not None else 0)
        if self.grid:
            arms += math.prod(len(v) for v in self.grid.values())
        arms += len(IDEAS) if self.ablation == "all" else len(self.ablation)
        return scenes * len(self.modes) * len(self.seeds) * max(arms, 1)

    def digest(self) -> str:
        blob = json.dumps(self.model_dump(mode="json"), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:12]


_UNION_BRANCHES = {"int", "float", "str", "bool", "none"}


def _format_errors(err: ValidationError, source: str) -> str:
    """The first error as one line naming the key path (``(and N more)`` when there are
    more); the branches pydantic tries for a union (``low.int``, ``low.float``) are one key."""
    lines: list[str] = []
    for e in err.errors():
        parts = [str(p) for p in e["loc"]]
        while len(parts) > 1 and (parts[-1] in _UNION_BRANCHES or parts[-1].endswith("]")):
            parts.pop()
        path = ".".join(parts) or "<root>"
        if any(line.startswith(f"{source}: {path}: ") for line in lines):
            continue
        msg = (
            "unknown key"
            if e["type"] == "extra_forbidden"
            else e["msg"].removeprefix("Value error, ")
        )
        got = e.get("input")
        got_s = "" if isinstance(got, dict) or e["type"] == "extra_forbidden" else f" (got {got!r})"
        lines.append(f"{source}: {path}: {msg}{got_s}")
    more = f" (and {len(lines) - 1} more)" if len(lines) > 1 else ""
    return lines[0] + more


def validate_spec(data: Any, source: str = "<spec>") -> SweepSpec:
    if not isinstance(data, dict):
        raise SpecError(f"{source}: the top level must be a mapping, got {type(data).__name__}")
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as err:
        raise SpecError(_format_errors(err, source)) from None


def load_spec(path: str | Path) -> SweepSpec:
    """Load and validate a spec; relative ``config`` and scene files resolve beside it."""
    p = Path(path)
    if not p.is_file():
        raise SpecError(f"sweep spec not found: {p}")
    data = read_yaml(p, SpecError)  # binary, not UTF-8, bad YAML: one line naming the file
    spec = validate_spec(data, source=p.name)
    base = p.resolve().parent

    def rel(f: str) -> str:
        return str(f if Path(f).is_absolute() else base / f)

    return spec.model_copy(
        update={
            "config": None if spec.config is None else rel(spec.config),
            "scenes": spec.scenes.model_copy(update={"files": [rel(f) for f in spec.scenes.files]}),
        }
    )
