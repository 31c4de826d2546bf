"""The HTML report of one run record: a summary table, then the paper's figures.

:func:`write_report` (called by the runner at the end of every run, and by
``cabletouch report RUN``) draws the figures with :mod:`app.record.figures` into
``<run>/figures/`` and writes ``<run>/report.html`` beside them (or with the
PNGs embedded, ``embed=True``, for a single self-contained file).

Every number of the summary table carries its exact value from
``result.json`` in a ``data-value`` attribute (JSON), next to the text shown
(millimetres, percent, seconds), so tools and tests can read the report back
without parsing the rounding. Files a failed run never wrote are listed, not
fatal.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.errors import RecordError
from app.record.figures import FigureSet, render_figures
from app.record.store import LoadedRecord, load_record, write_atomic

METRIC_ROWS: tuple[tuple[str, str, str], ...] = (
    # key in result["metrics"], label, unit kind
    ("icp_rmse_m", "ICP RMSE", "mm"),
    ("centerline_mean_m", "centreline mean error", "mm"),
    ("hausdorff_m", "Hausdorff distance", "mm"),
    ("completeness", "completeness", "percent"),
    ("feelable_completeness", "feelable completeness", "percent"),
    ("hidden_completeness", "hidden completeness", "percent"),
    ("hidden_feelable_completeness", "hidden feelable completeness", "percent"),
    ("hidden_solid_completeness", "hidden solid completeness", "percent"),
    ("topology_ok", "topology", "bool"),
    ("topology_feelable_ok", "topology (ends a pad can reach)", "bool"),
    ("cable_count", "cables found", "int"),
)
RUN_ROWS: tuple[tuple[str, str, str], ...] = (
    ("touches", "touches", "int"),
    ("robot_time_s", "robot time", "s"),
    ("wall_time_s", "wall time", "s"),
    ("mode", "mode", "text"),
    ("scene", "scene", "text"),
    ("status", "status", "text"),
    ("reason", "reason", "text"),
)


def format_value(value: Any, kind: str) -> str:
    """The text a reader sees for one value: mm, %, s, yes/no; '-' when absent."""
    if value is None:
        return "-"
    if kind == "mm" and isinstance(value, int | float):
        return f"{value * 1000:.2f} mm"
    if kind == "percent" and isinstance(value, int | float):
        return f"{value * 100:.1f} %"
    if kind == "s" and isinstance(value, int | float):
        return f"{value:.1f} s"
    if kind == "bool":
        return "ok" if value else "wrong"
    return str(value)


def _cell(key: str, value: Any, kind: str) -> str:
    raw = html.escape(json.dumps(value), quote=True)
    return (
        f'<td data-key="{html.escape(key)}" data-value="{raw}">'
        f"{html.escape(format_value(value, kind))}</td>"
    )


def _row(label: str, key: str, value: Any, kind: str) -> str:
    return f"<tr><th>{html.escape(label)}</th>{_cell(key, value, kind)}</tr>"


def summary_rows(record: LoadedRecord) -> list[str]:
    """The summary table's rows: the run's metrics, touches, times, mode, scene, config hash."""
    res = record.result or {}
    mf = record.manifest
    metrics = res.get("metrics") or {}
    rows = [_row(label, key, metrics.get(key), kind) for key, label, kind in METRIC_ROWS]
    for key, label, kind in RUN_ROWS:
        value = res.get(key)
        if value is None and key in ("mode", "scene"):
            value = mf.get(key)
        rows.append(_row(label, key, value, kind))
    rows.append(_row("configuration hash", "config_digest", mf.get("config_digest"), "text"))
    rows.append(_row("seed", "seed", mf.get("seed"), "text"))
    rows.append(_row("git commit", "git_commit", mf.get("git_commit"), "text"))
    rows.append(_row("started", "start_time", mf.get("start_time"), "text"))
    return rows


def _cable_table(record: LoadedRecord) -> str:
    cables = (record.result or {}).get("cables") or []
    if not cables:
        return "<p>No cable model in the record.</p>"
    head = (
        "<tr><th>cable</th><th>length</th><th>touched fraction</th><th>points</th>"
        "<th>spline degree</th><th>knots</th></tr>"
    )
    body = []
    for i, c in enumerate(cables):
        spline = c.get("spline") or {}
        body.append(
            f"<tr><td>{i}</td>{_cell(f'cables.{i}.length_m', c.get('length_m'), 'mm')}"
            f"{_cell(f'cables.{i}.touched_fraction', c.get('touched_fraction'), 'percent')}"
            f"<td>{len(c.get('points') or [])}</td><td>{spline.get('degree', '-')}</td>"
            f"<td>{len(spline.get('knots') or [])}</td></tr>"
        )
    return f"<table>{head}{''.join(body)}</table>"


def _counts_table(title: str, counts: Counter[str]) -> str:
    if not counts:
        return f"<p>{html.escape(title)}: none recorded.</p>"
    cells = "".join(
        f"<tr><td>{html.escape(str(k))}</td><td>{v}</td></tr>"
        for k, v in sorted(counts.items(), key=lambda kv: (-kv[1], str(kv[0])))
    )
    return f"<table><tr><th>{html.escape(title)}</th><th>count</th></tr>{cells}</table>"


def _failures_html(record: LoadedRecord, limit: int = 50) -> str:
    """The behaviours that failed during the run (``failure`` events): when, which, why."""
    fails = [e for e in record.events if e.get("kind") == "failure"]
    if not fails:
        return ""
    rows = "".join(
        f"<tr><td>{html.escape(format_value(e.get('t'), 's'))}</td>"
        f"<td>{html.escape(str(e.get('node', '?')))}</td>"
        f"<td>{html.escape(str(e.get('reason', '')))}</td></tr>"
        for e in fails[:limit]
    )
    more = f"<p>... and {len(fails) - limit} more.</p>" if len(fails) > limit else ""
    return (
        f'<h3>Failures of behaviours ({len(fails)})</h3><table id="failures">'
        f"<tr><th>robot time</th><th>behaviour</th><th>reason</th></tr>{rows}</table>{more}"
    )


def _plane_html(record: LoadedRecord) -> str:
    plane = next((e for e in record.events if e.get("kind") == "plane"), None)
    if not plane or plane.get("normal") is None:
        return ""
    n = ", ".join(f"{float(v):.3f}" for v in plane["normal"])
    return (
        f"<p>Support plane (RANSAC): normal [{html.escape(n)}], "
        f"{html.escape(str(plane.get('inliers', '?')))} inliers.</p>"
    )


def ply_vertex_count(path: Path) -> int | None:
    """The vertex count a PLY header declares (``None`` when it is not a PLY)."""
    try:
        with open(path, "rb") as fh:
            if fh.readline().strip() != b"ply":
                return None
            for _ in range(64):
                line = fh.readline()
                if not line or line.strip() == b"end_header":
                    break
                parts = line.split()
                if parts[:2] == [b"element", b"vertex"] and len(parts) == 3:
                    return int(parts[2])
    except (OSError, ValueError):
        return None
    return None


def _clouds_html(run_dir: Path) -> str:
    """The record's point clouds (PLY, the interchange format) with their sizes."""
    folder = run_dir / "clouds"
    files = sorted(folder.glob("*.ply")) if folder.is_dir() else []
    if not files:
        return ""
    rows = "".join(
        f'<tr><td><a href="clouds/{html.escape(p.name)}">{html.escape(p.name)}</a></td>'
        f"<td>{ply_vertex_count(p) if ply_vertex_count(p) is not None else '?'}</td></tr>"
        for p in files
    )
    return (
        f'<h2>Point clouds</h2><table id="clouds"><tr><th>PLY file</th><th>points</th>'
        f"</tr>{rows}</table>"
    )


def _image_src(path: Path, run_dir: Path, embed: bool) -> str:
    if embed:
        return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()
    return (
        html.escape(path.relative_to(run_dir).as_posix())
        if path.is_relative_to(run_dir)
        else html.escape(path.as_uri())
    )


def _figures_html(figs: FigureSet, run_dir: Path, embed: bool) -> str:
    parts = []
    for k, f in enumerate(figs.produced, start=1):
        src = _image_src(f.path, run_dir, embed)
        note = (
            ""
            if not f.missing
            else f"<br><small>partial: missing {html.escape(', '.join(f.missing))}</small>"
        )
        parts.append(
            f'<figure id="fig-{f.spec.name}"><img src="{src}" alt="{f.spec.name}" '
            f'width="900" height="600"><figcaption>Figure {k}. '
            f"{html.escape(f.spec.caption)}{note}</figcaption></figure>"
        )
    return "\n".join(parts)


def _missing_html(record: LoadedRecord, figs: FigureSet) -> str:
    items = []
    if not record.complete:
        items.append("<li><b>result.json</b>: the run did not finish (incomplete record)</li>")
    for stream, n in record.torn_lines.items():
        items.append(f"<li>{html.escape(stream)}.jsonl: {n} torn line(s) skipped</li>")
    for f in figs.skipped:
        why = f.error or ("no input: " + ", ".join(f.missing) if f.missing else "nothing to draw")
        items.append(
            f'<li class="skipped" data-figure="{f.spec.name}"><b>{f.spec.name}</b> '
            f"not drawn ({html.escape(why)})</li>"
        )
    if not items:
        return ""
    return f'<h2>Missing</h2><ul id="missing">{"".join(items)}</ul>'


_NO_FIGURES_HTML = (
    '<p id="no-figures">Not drawn for this run (<code>--no-figures</code>, as a sweep\'s runs '
    "are); <code>cabletouch report RUN</code> draws them.</p>"
)

_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:960px;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;font-size:14px}
th{background:#f3f3f3}
figure{margin:1.5em 0}
figcaption{font-size:14px;color:#444}
.bad{color:#b00}
pre{background:#f7f7f7;padding:0.6em;font-size:12px;overflow:auto}
"""


def render_html(
    record: LoadedRecord,
    figs: FigureSet,
    embed: bool = False,
    elapsed_s: float | None = None,
    figures_drawn: bool = True,
) -> str:
    """The report page of a loaded record whose figures are drawn.

    ``figures_drawn=False``: a page of the record without figures (a run of a
    sweep); it says so and how to draw them.
    """
    res = record.result or {}
    scene = res.get("scene") or record.manifest.get("scene", "?")
    mode = res.get("mode") or record.manifest.get("mode", "?")
    status = res.get("status", "incomplete")
    status_cls = "" if status == "completed" else ' class="bad"'
    config = json.dumps(record.manifest.get("config"), indent=1, sort_keys=True)
    stamp = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    took = f" in {elapsed_s:.2f} s" if elapsed_s is not None else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>cabletouch run: {html.escape(str(scene))} ({html.escape(str(mode))})</title>
<style>{_STYLE}</style></head><body>
<h1>cabletouch run: {html.escape(str(scene))}, {html.escape(str(mode))} mode</h1>
<p{status_cls}>Status: <b>{html.escape(str(status))}</b>
{html.escape(str(res.get("reason") or ""))}</p>
<h2>Summary</h2>
<table id="summary">{"".join(summary_rows(record))}</table>
<h2>Cables</h2>
{_cable_table(record)}
<h2>Touches and events</h2>
{_counts_table("touch decision", Counter(t.get("decision", "none") for t in record.touches))}
{_counts_table("event", Counter(e.get("kind", "?") for e in record.events))}
<p>{len(record.ticks)} tick log line(s) recorded.</p>
{_plane_html(record)}
{_failures_html(record)}
{_missing_html(record, figs)}
<h2>Figures</h2>
{_figures_html(figs, record.path, embed) if figures_drawn else _NO_FIGURES_HTML}
{_clouds_html(record.path)}
<h2>Configuration</h2>
<details><summary>effective configuration (hash
{html.escape(str(record.manifest.get("config_digest")))})</summary>
<pre>{html.escape(config)}</pre></details>
<p><small>Report written {stamp}{took} from {html.escape(str(record.path))}.</small></p>
</body></html>
"""


def write_report(
    run_dir: str | Path,
    embed: bool = False,
    clock: Callable[[], float] = time.perf_counter,
    figures: bool = True,
) -> Path:
    """Draw the figures of the record at ``run_dir`` and write its ``report.html``.

    ``figures=False`` writes the same page (summary, missing inputs, clouds,
    configuration) without drawing the figures: what a sweep's runs need, at a
    fraction of the cost; ``cabletouch report RUN`` draws them later.

    Raises ``FileNotFoundError`` when ``run_dir`` is not a run record (no
    manifest), :class:`RecordError` when it is damaged (and then removes the
    old report and figures, so nothing stale passes for the record's report).
    Never fails on a missing figure input: the page lists it.
    """
    start = clock()
    try:
        record = load_record(run_dir)
    except RecordError:
        remove_stale_report(Path(run_dir))
        raise
    figs = render_figures(record) if figures else FigureSet([])
    out = record.path / "report.html"
    page = render_html(record, figs, embed=embed, elapsed_s=clock() - start, figures_drawn=figures)
    write_atomic(out, page)
    return out


def remove_stale_report(run_dir: Path) -> None:
    """Delete a previous ``report.html`` and ``figures/*.png`` of a record (damaged now)."""
    (run_dir / "report.html").unlink(missing_ok=True)
    figures = run_dir / "figures"
    if figures.is_dir():
        for png in figures.glob("*.png"):
            png.unlink()
