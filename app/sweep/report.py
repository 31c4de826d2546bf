"""``cabletouch sweep report DIR``: the answers of a sweep, from its results table.

* per arm and mode, every figure's mean with a bootstrap 95 % interval (percentile method,
  ``scipy.stats.bootstrap``, seeded) over the runs that measured it;
* per arm, the paired difference against the ``baseline`` arm in the same mode on the same
  scenes and seeds (the mean of the per-scene differences, with its bootstrap interval),
  and default minus paper on the baseline arm when both modes ran;
* plots (matplotlib, ``DIR/figures/``): each figure against each swept parameter (every
  run a dot, the arm's mean and interval a bar), and the ablation bars (each idea switched
  off: its paired difference per figure).

Written to ``DIR/report.md``; the failed runs are listed with their reasons.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.bench import FIELDS, HIGHER_IS_BETTER
from app.sweep.plan import BASELINE

N_RESAMPLES = 2000
CONFIDENCE = 0.95

TITLES = {
    "icp_rmse_m": "ICP RMSE [mm]",
    "centerline_mean_m": "centreline mean [mm]",
    "hausdorff_m": "Hausdorff [mm]",
    "completeness": "completeness [%]",
    "feelable_completeness": "feelable completeness [%]",
    "hidden_feelable_completeness": "hidden feelable [%]",
    "hidden_solid_completeness": "hidden solid [%]",
    "topology_ok": "topology ok [%]",
    "topology_feelable_ok": "topology ok, ends a pad can reach [%]",
    "touches": "touches",
    "robot_time_s": "robot time [s]",
    "wall_time_s": "wall time [s]",
}
assert set(FIELDS) <= set(TITLES), "every bench figure needs a title in the sweep report"
SCALE = {
    "icp_rmse_m": 1e3,
    "centerline_mean_m": 1e3,
    "hausdorff_m": 1e3,
    "completeness": 100.0,
    "feelable_completeness": 100.0,
    "hidden_feelable_completeness": 100.0,
    "hidden_solid_completeness": 100.0,
    "topology_ok": 100.0,
    "topology_feelable_ok": 100.0,
}


class ReportError(ValueError):
    """No sweep to report on; the message names the folder."""


def _value(r: dict[str, Any], f: str) -> float | None:
    v = r.get(f)
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def interval(values: Sequence[float], seed: int = 0) -> tuple[float, float | None, float | None]:
    """Mean and bootstrap 95 % interval of the mean (``None`` bounds with fewer than 2 values)."""
    from scipy.stats import bootstrap

    x = np.asarray(values, dtype=float)
    mean = float(x.mean())
    if x.size < 2:
        return mean, None, None
    if np.all(x == x[0]):
        return mean, mean, mean
    res = bootstrap(
        (x,),
        np.mean,
        confidence_level=CONFIDENCE,
        n_resamples=N_RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return mean, float(res.confidence_interval.low), float(res.confidence_interval.high)


def _pair_key(r: dict[str, Any]) -> tuple[Any, Any]:
    return (r.get("scene_label"), r.get("seed"))


def arm_statistics(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """``(arm, mode) -> {runs, completed, figures: {f: (n, mean, low, high)}}``."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["arm"], r["mode"])].append(r)
    stats = {}
    for key, mine in groups.items():
        figs = {}
        for f in FIELDS:
            vals = [v for r in mine if (v := _value(r, f)) is not None]
            figs[f] = (len(vals), *interval(vals)) if vals else (0, None, None, None)
        stats[key] = {
            "runs": len(mine),
            "completed": sum(r["status"] == "completed" for r in mine),
            "figures": figs,
        }
    return stats


def paired_differences(
    rows: Sequence[dict[str, Any]],
    arm: str,
    mode: str,
    ref_arm: str = BASELINE,
    ref_mode: str | None = None,
) -> dict[str, tuple[int, float | None, float | None, float | None]]:
    """Per figure: pairs, mean of (arm - reference) on the same scenes and seeds, interval."""
    ref_mode = mode if ref_mode is None else ref_mode
    ref = {_pair_key(r): r for r in rows if r["arm"] == ref_arm and r["mode"] == ref_mode}
    mine = {_pair_key(r): r for r in rows if r["arm"] == arm and r["mode"] == mode}
    out = {}
    for f in FIELDS:
        d = [
            a - b
            for k, r in mine.items()
            if k in ref and (a := _value(r, f)) is not None and (b := _value(ref[k], f)) is not None
        ]
        out[f] = (len(d), *interval(d)) if d else (0, None, None, None)
    return out


def _fmt(f: str, v: float | None, signed: bool = False) -> str:
    if v is None:
        return "-"
    v = v * SCALE.get(f, 1.0)
    digits = 2 if f.endswith("_m") else 1
    return f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"


def _cell(f: str, s: tuple, signed: bool = False) -> str:
    n, mean, lo, hi = s
    if not n:
        return "-"
    ci = "" if lo is None else f" [{_fmt(f, lo, signed)}, {_fmt(f, hi, signed)}]"
    return f"{_fmt(f, mean, signed)}{ci}"


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(c) + " |" for c in body),
    ]


def _swept(rows: Sequence[dict[str, Any]], folder: Path) -> dict[str, dict[str, Any]]:
    """``key -> {arm: value}`` for the grid and sample arms, and the baseline's own value
    (from its configuration in ``folder/configs``, when there)."""
    import yaml

    out: dict[str, dict[str, Any]] = defaultdict(dict)
    for r in rows:
        if r.get("arm_kind") in ("grid", "sample"):
            for k, v in json.loads(r.get("overrides") or "{}").items():
                if isinstance(v, int | float) and not isinstance(v, bool):  # plottable
                    out[k][r["arm"]] = v
    base = next((r for r in rows if r["arm"] == BASELINE), None)
    cfg_path = folder / "configs" / f"{base['config_hash']}.yaml" if base else None
    if cfg_path is not None and cfg_path.is_file():
        cfg = yaml.safe_load(cfg_path.read_text())
        for key, values in out.items():
            section, _, name = key.partition(".")
            v = (cfg.get(section) or {}).get(name)
            if isinstance(v, int | float) and not isinstance(v, bool):
                values[BASELINE] = v
    return dict(out)


def _plot_parameter(
    rows: Sequence[dict[str, Any]],
    key: str,
    swept: dict[str, dict[str, Any]],
    stats: dict,
    modes: Sequence[str],
    path: Path,
) -> Path:
    """Every figure against ``key``: per mode, one line per value of the other swept keys
    (a grid's θ held while Δy varies), each point an arm's mean with its 95 % interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arm_value = swept[key]
    others = [k for k in swept if k != key]

    def held(arm: str) -> str:
        return ", ".join(f"{k.rpartition('.')[2]}={swept[k].get(arm, '?')}" for k in others)

    def order(group: str) -> list[tuple[int, float | str]]:
        out: list[tuple[int, float | str]] = []
        for part in group.split(", ") if group else []:
            v = part.partition("=")[2]
            try:
                out.append((0, float(v)))
            except ValueError:
                out.append((1, v))
        return out

    groups = sorted({held(a) for a in arm_value}, key=order)
    fig, axes = plt.subplots(3, 3, figsize=(13, 10))
    for ax, f in zip(axes.ravel(), FIELDS):
        for j, mode in enumerate(modes):
            for g, group in enumerate(groups):
                arms = {a: x for a, x in arm_value.items() if held(a) == group}
                colour = f"C{(j * len(groups) + g) % 10}"
                xs, ys = [], []
                for r in rows:
                    if r["arm"] in arms and r["mode"] == mode and (v := _value(r, f)) is not None:
                        xs.append(float(arms[r["arm"]]))
                        ys.append(v * SCALE.get(f, 1.0))
                if not xs:
                    continue
                ax.scatter(xs, ys, s=10, alpha=0.35, color=colour)
                pts = sorted(
                    (float(x), stats[(a, mode)]["figures"][f])
                    for a, x in arms.items()
                    if (a, mode) in stats and stats[(a, mode)]["figures"][f][0]
                )
                sc = SCALE.get(f, 1.0)
                mx = [x for x, _ in pts]
                my = [s[1] * sc for _, s in pts]
                lo = [(s[1] - (s[2] if s[2] is not None else s[1])) * sc for _, s in pts]
                hi = [((s[3] if s[3] is not None else s[1]) - s[1]) * sc for _, s in pts]
                label = f"{mode}" + (f", {group}" if group else "") + " (mean, 95 % CI)"
                ax.errorbar(mx, my, yerr=[lo, hi], color=colour, marker="o", capsize=3, label=label)
        ax.set_xlabel(key)
        ax.set_title(TITLES[f], fontsize=10)
        ax.grid(alpha=0.3)
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle(f"every figure against {key}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _plot_ablation(diffs: dict[str, dict[str, tuple]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arms = list(diffs)
    fig, axes = plt.subplots(3, 3, figsize=(14, 11))
    y = np.arange(len(arms))
    for ax, f in zip(axes.ravel(), FIELDS):
        s = SCALE.get(f, 1.0)
        means = [(diffs[a][f][1] or 0.0) * s for a in arms]
        lo = [
            (
                (diffs[a][f][1] or 0.0)
                - (diffs[a][f][2] if diffs[a][f][2] is not None else diffs[a][f][1] or 0.0)
            )
            * s
            for a in arms
        ]
        hi = [
            (
                (diffs[a][f][3] if diffs[a][f][3] is not None else diffs[a][f][1] or 0.0)
                - (diffs[a][f][1] or 0.0)
            )
            * s
            for a in arms
        ]
        good = f in HIGHER_IS_BETTER
        colors = ["C2" if (m > 0) == good and m != 0 else "C3" for m in means]
        ax.barh(y, means, xerr=[lo, hi], color=colors, capsize=2)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(y, [a.removeprefix("no_") for a in arms], fontsize=7)
        ax.set_title(f"Δ {TITLES[f]} ({'higher' if good else 'lower'} is better)", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle(
        "each default-mode idea switched off alone: paired difference to the baseline "
        "(green: switching it off helps, red: the idea pays)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def render_report(rows: Sequence[dict[str, Any]], folder: Path) -> str:
    """The Markdown text; plots are written under ``folder/figures``."""
    figures = folder / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    spec = (
        json.loads((folder / "spec.json").read_text()) if (folder / "spec.json").is_file() else {}
    )
    order = (
        {
            a: i
            for i, a in enumerate(
                dict.fromkeys(p["arm"] for p in json.loads((folder / "plan.json").read_text()))
            )
        }
        if (folder / "plan.json").is_file()
        else {}
    )
    stats = arm_statistics(rows)
    arms = sorted({r["arm"] for r in rows}, key=lambda a: (order.get(a, len(order)), a))
    modes = [m for m in ("paper", "default") if any(r["mode"] == m for r in rows)]
    commits = sorted({str(r.get("git_commit")) for r in rows})
    failed = [r for r in rows if r["status"] != "completed"]
    lines = [
        f"# Sweep {spec.get('name', folder.name)}",
        "",
        f"{len(rows)} run(s) in `{folder / 'rows'}`, {len(failed)} not completed; "
        f"engines {', '.join(sorted({str(r.get('engine')) for r in rows}))}; "
        f"git commit(s) {', '.join(f'`{c[:12]}`' for c in commits)}.",
        "",
        "Means over the runs that measured each figure, with bootstrap 95 % intervals "
        f"(percentile, {N_RESAMPLES} resamples) in brackets.",
        "",
    ]
    for mode in modes:
        body = [
            [a, f"{stats[(a, mode)]['runs']} ({stats[(a, mode)]['completed']})"]
            + [_cell(f, stats[(a, mode)]["figures"][f]) for f in FIELDS]
            for a in arms
            if (a, mode) in stats
        ]
        lines += [
            f"## Every arm, {mode} mode",
            "",
            *_table(["arm", "runs (completed)"] + [TITLES[f] for f in FIELDS], body),
            "",
        ]
    has_base = any(r["arm"] == BASELINE for r in rows)
    ablation: dict[str, dict[str, tuple]] = {}
    if has_base:
        for mode in modes:
            body = []
            for a in arms:
                if a == BASELINE or (a, mode) not in stats:
                    continue
                d = paired_differences(rows, a, mode)
                if a.startswith("no_") and mode == "default":
                    ablation[a] = d
                n = max(v[0] for v in d.values())
                body.append([a, str(n)] + [_cell(f, d[f], signed=True) for f in FIELDS])
            if body:
                lines += [
                    f"## Paired difference to the baseline arm, {mode} mode",
                    "",
                    "Arm minus baseline on the same scenes and seeds.",
                    "",
                    *_table(["arm", "pairs"] + [f"Δ {TITLES[f]}" for f in FIELDS], body),
                    "",
                ]
        if {"paper", "default"} <= set(modes):
            d = paired_differences(rows, BASELINE, "default", BASELINE, "paper")
            body = [
                [
                    TITLES[f],
                    str(d[f][0]),
                    _cell(f, d[f], signed=True),
                    "higher" if f in HIGHER_IS_BETTER else "lower",
                ]
                for f in FIELDS
            ]
            lines += [
                "## Default minus paper (baseline arm, same scenes)",
                "",
                *_table(["figure", "pairs", "default - paper", "better"], body),
                "",
            ]
    plots: list[Path] = []
    swept = _swept(rows, folder)
    for key in swept:
        safe = key.replace(".", "_")
        plots.append(_plot_parameter(rows, key, swept, stats, modes, figures / f"vs_{safe}.png"))
    if ablation:
        plots.append(_plot_ablation(ablation, figures / "ablation.png"))
    if plots:
        lines += ["## Plots", ""] + [f"![{p.stem}](figures/{p.name})" for p in plots] + [""]
    if failed:
        lines += [
            "## Runs not completed",
            "",
            *_table(
                ["run", "status", "reason"],
                [
                    [
                        str(r["id"]),
                        str(r["status"]),
                        str(r.get("reason") or "").replace("|", "/")[:160],
                    ]
                    for r in failed
                ],
            ),
            "",
        ]
    return "\n".join(lines)


def write_report(folder: Path) -> Path:
    """Write ``folder/report.md`` (and its plots) from the folder's results table."""
    from app.record.store import write_atomic
    from app.sweep.table import DamagedTableError, ResultsTable

    if not folder.is_dir():
        raise ReportError(f"no such sweep folder: {folder}")
    path = folder / "report.md"
    try:
        rows = ResultsTable(folder).rows()
        for name in ("spec.json", "plan.json"):
            _check_json(folder / name)
    except (DamagedTableError, ReportError):
        _remove_stale_report(folder)  # an old report must not pass for this table's
        raise
    if not rows:
        raise ReportError(
            f"{folder}: no results table rows (rows/*.parquet): not a sweep "
            f"folder, or nothing finished yet"
        )
    write_atomic(path, render_report(rows, folder))
    return path


def _check_json(path: Path) -> None:
    """Refuse a damaged ``spec.json`` / ``plan.json`` (a missing one is allowed)."""
    if not path.is_file():
        return
    try:
        json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ReportError(f"{path}: damaged ({err})") from None


def _remove_stale_report(folder: Path) -> None:
    import shutil

    (folder / "report.md").unlink(missing_ok=True)
    shutil.rmtree(folder / "figures", ignore_errors=True)
