"""The sweep spec loader and the plan: arms, scenes, jobs, keys."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from app.sweep.plan import plan_arms, plan_jobs
from app.sweep.spec import SpecError, load_spec, validate_spec

BUILTIN = ["cs1_clear", "cs1_occluded", "cs2_clear", "cs2_occluded", "long_gap", "tangle"]


def _builtin() -> list[str]:
    return list(BUILTIN)


def _write(tmp_path: Path, data: dict, name: str = "spec.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def test_a_good_spec_plans_baseline_grid_and_ablation(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        {
            "name": "study",
            "scenes": {
                "builtin": ["cs1_clear", "cs2_occluded"],
                "random": {"first_seed": 7, "count": 2},
            },
            "modes": ["paper", "default"],
            "grid": {"parameters.delta_y": [0.005, 0.02], "parameters.theta_deg": [10.0]},
            "ablation": ["prediction", "join_stop"],
        },
    )
    spec = load_spec(p)
    arms = plan_arms(spec)
    assert [a.name for a in arms] == [
        "baseline",
        "delta_y=0.005,theta_deg=10",
        "delta_y=0.02,theta_deg=10",
        "no_prediction",
        "no_join_stop",
    ]
    jobs = plan_jobs(spec, tmp_path / "out", builtin=_builtin)
    # 4 scenes: (baseline + 2 grid arms) x 2 modes + 2 ablations x default only
    assert len(jobs) == 4 * (3 * 2 + 2)
    assert len({j["run_key"] for j in jobs}) == len(jobs)
    assert (tmp_path / "out" / "scenes" / "random_7.yaml").is_file()
    no_pred = [j for j in jobs if j["arm"] == "no_prediction"]
    assert {j["mode"] for j in no_pred} == {"default"}
    cfg = yaml.safe_load(no_pred[0]["config_yaml"])
    assert "prediction" in cfg["exploration"]["disabled_ideas"]
    g = next(j for j in jobs if j["arm"] == "delta_y=0.005,theta_deg=10")
    cfg = yaml.safe_load(g["config_yaml"])
    assert cfg["parameters"]["delta_y"] == 0.005 and cfg["parameters"]["theta_deg"] == 10.0
    assert cfg["parameters"]["mode"] == g["mode"]
    assert json.loads(g["overrides"]) == {"parameters.delta_y": 0.005, "parameters.theta_deg": 10.0}
    # the same spec plans the same keys again (resume relies on it)
    assert [j["run_key"] for j in plan_jobs(spec, tmp_path / "out", builtin=_builtin)] == [
        j["run_key"] for j in jobs
    ]


def test_a_seeded_sample_is_reproducible_and_in_range(tmp_path: Path) -> None:
    data = {
        "scenes": {"builtin": ["cs1_clear"]},
        "modes": ["default"],
        "baseline": False,
        "sample": {
            "n": 5,
            "seed": 3,
            "keys": {
                "parameters.theta_deg": {"low": 5.0, "high": 45.0},
                "exploration.touch_retries": {"low": 0, "high": 4},
                "parameters.t_H": {"choices": [0.0008, 0.0011]},
            },
        },
    }
    a = plan_arms(validate_spec(data))
    b = plan_arms(validate_spec(data))
    assert [x.overrides for x in a] == [x.overrides for x in b] and len(a) == 5
    for arm in a:
        o = arm.overrides
        assert 5.0 <= o["parameters.theta_deg"] <= 45.0
        assert isinstance(o["exploration.touch_retries"], int)
        assert 0 <= o["exploration.touch_retries"] <= 4
        assert o["parameters.t_H"] in (0.0008, 0.0011)
    other = plan_arms(validate_spec({**data, "sample": {**data["sample"], "seed": 4}}))
    assert [x.overrides for x in other] != [x.overrides for x in a]


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (
            {"scenes": {"builtin": ["cs1_clear"]}, "grid": {"parameters.delta_yy": [1]}},
            "grid: 'parameters.delta_yy': parameters has no field 'delta_yy'",
        ),
        (
            {"scenes": {"builtin": ["cs1_clear"], "random": {"cnt": 3}}},
            "scenes.random.cnt: unknown key",
        ),
        ({"scenes": {"builtin": ["cs1_clear"]}, "modez": ["paper"]}, "modez: unknown key"),
        ({"scenes": {"builtin": ["cs1_clear"]}, "modes": ["fast"]}, "modes.0: Input should be"),
        (
            {"scenes": {"builtin": ["cs1_clear"]}, "ablation": ["no_such_idea"]},
            "ablation: unknown idea(s) ['no_such_idea']",
        ),
        (
            {"scenes": {"builtin": ["cs1_clear"]}, "modes": ["paper"], "ablation": "all"},
            "modes must hold default",
        ),
        ({"scenes": {}}, "name at least one scene"),
        (
            {
                "scenes": {"builtin": ["cs1_clear"]},
                "sample": {"n": 2, "keys": {"parameters.theta_deg": {"low": 9, "high": 1}}},
            },
            "sample.keys.parameters.theta_deg: low (9) must not exceed high (1)",
        ),
    ],
)
def test_a_bad_spec_is_refused_naming_the_key(tmp_path: Path, data: dict, needle: str) -> None:
    with pytest.raises(SpecError) as err:
        load_spec(_write(tmp_path, data, "bad.yaml"))
    assert needle in str(err.value) and str(err.value).startswith("bad.yaml: ")


def test_a_value_out_of_the_cells_range_is_refused_at_planning(tmp_path: Path) -> None:
    spec = validate_spec(
        {"scenes": {"builtin": ["cs1_clear"]}, "grid": {"parameters.delta_y": [0.01, -0.5]}}
    )
    with pytest.raises(
        SpecError,
        match=r"arm delta_y=-0.5: parameters.delta_y: Input should "
        r"be greater than 0",
    ):
        plan_jobs(spec, tmp_path, builtin=_builtin)


def test_an_unknown_scene_or_missing_file_is_named(tmp_path: Path) -> None:
    spec = validate_spec({"scenes": {"builtin": ["cs9"]}})
    with pytest.raises(SpecError, match=r"scenes.builtin: unknown scene\(s\) \['cs9'\]"):
        plan_jobs(spec, tmp_path, builtin=_builtin)
    spec = load_spec(_write(tmp_path, {"scenes": {"files": ["nowhere.yaml"]}}))
    with pytest.raises(SpecError, match=r"scenes.files: .*nowhere.yaml"):
        plan_jobs(spec, tmp_path, builtin=_builtin)


@pytest.mark.parametrize(("name", "runs", "arms"), [("ablation", 578, 17), ("sensitivity", 60, 10)])
def test_the_shipped_study_specs_plan_their_runs(
    tmp_path: Path, name: str, runs: int, arms: int
) -> None:
    spec = load_spec(Path(__file__).resolve().parents[2] / "bench" / "specs" / f"{name}.yaml")
    assert len(plan_arms(spec)) == arms
    assert len(plan_jobs(spec, tmp_path)) == runs
