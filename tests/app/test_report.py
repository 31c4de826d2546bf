"""report.html: its summary equals result.json, its figures exist, a partial run is listed."""

from __future__ import annotations

import base64
import json
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest
from test_report_synthetic import build_record

from app.cli import main as cabletouch
from app.record.figures import FIGURES
from app.record.report import format_value, write_report


class _Page(HTMLParser):
    """Collects the summary cells (data-key -> (data-value, text)), images and missing items."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: dict[str, tuple[object, str]] = {}
        self.images: list[str] = []
        self.skipped: list[str] = []
        self._key: str | None = None
        self._text = ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "td" and "data-key" in a:
            self._key, self._value, self._text = a["data-key"], json.loads(a["data-value"]), ""
        if tag == "img":
            self.images.append(a["src"])
        if tag == "li" and a.get("class") == "skipped":
            self.skipped.append(a["data-figure"])

    def handle_data(self, data: str) -> None:
        if self._key is not None:
            self._text += data

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._key is not None:
            self.cells[self._key] = (self._value, self._text)
            self._key = None


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text())
    return page


@pytest.fixture(scope="module")
def full_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, _Page]:
    run = build_record(tmp_path_factory.mktemp("rep") / "run")
    out = write_report(run)
    return out, _parse(out)


def test_a_report_without_figures_has_the_same_numbers_and_says_how_to_draw_them(
    full_report, tmp_path: Path
) -> None:
    """``write_report(figures=False)`` (a sweep's runs): the page's data, no PNG drawn."""
    out, page = full_report
    run = build_record(tmp_path / "run")
    bare = write_report(run, figures=False)
    bare_page = _parse(bare)
    same = {k: v for k, v in page.cells.items() if k != "start_time"}  # a record of its own
    assert {k: bare_page.cells[k] for k in same} == same and len(same) > 20
    assert page.images and bare_page.images == [] and bare_page.skipped == []
    assert not list((run / "figures").glob("*.png"))
    assert "cabletouch report RUN" in bare.read_text()


def test_summary_numbers_equal_result_json(full_report) -> None:
    out, page = full_report
    assert out == out.parent / "report.html"
    result = json.loads((out.parent / "result.json").read_text())
    manifest = json.loads((out.parent / "manifest.json").read_text())
    for key, value in result["metrics"].items():
        assert page.cells[key][0] == value, key
    for key in ("touches", "robot_time_s", "wall_time_s", "mode", "scene", "status"):
        assert page.cells[key][0] == result[key], key
    assert page.cells["config_digest"][0] == manifest["config_digest"] == "abc123def456"
    assert page.cells["cables.0.length_m"][0] == result["cables"][0]["length_m"]
    # what a reader sees: millimetres, percent, seconds
    assert page.cells["icp_rmse_m"][1] == "1.23 mm"
    assert page.cells["hausdorff_m"][1] == "4.32 mm"
    assert page.cells["completeness"][1] == "98.8 %"
    assert page.cells["robot_time_s"][1] == "83.2 s"
    assert page.cells["topology_ok"][1] == "ok"
    assert page.cells["touches"][1] == "12"


def test_every_figure_is_beside_the_report_at_900x600(full_report) -> None:
    out, page = full_report
    assert page.images == [f"figures/{s.name}.png" for s in FIGURES]
    for src in page.images:
        img = cv2.imread(str(out.parent / src))
        assert img is not None and img.shape == (600, 900, 3), src
    assert page.skipped == []
    assert 'id="missing"' not in out.read_text()


def test_embedded_report_is_one_self_contained_file(tmp_path: Path) -> None:
    run = build_record(tmp_path / "run")
    page = _parse(write_report(run, embed=True))
    assert len(page.images) == len(FIGURES)
    for src in page.images:
        assert src.startswith("data:image/png;base64,")
        png = base64.b64decode(src.split(",", 1)[1])
        img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (600, 900, 3)


def test_an_incomplete_run_gets_a_report_listing_what_is_missing(tmp_path: Path) -> None:
    run = build_record(tmp_path / "run", drop=("clouds", "ground_truth.json"), with_result=False)
    out = write_report(run)
    text = out.read_text()
    page = _parse(out)
    assert "incomplete record" in text
    assert page.cells["icp_rmse_m"] == (None, "-")
    assert page.cells["scene"][0] == "synthetic_occluded"  # from the manifest
    assert {"skeleton_support", "downsampled", "merged", "spline", "error"} <= set(page.skipped)
    assert "clouds/support.ply" in text and "ground_truth.json" in text
    assert "figures/rgb.png" in page.images and "figures/first_sort.png" in page.images


def test_the_reason_of_a_failure_is_shown_escaped(tmp_path: Path) -> None:
    run = build_record(tmp_path / "run")
    res = json.loads((run / "result.json").read_text())
    res.update(status="failed", reason="IK <unreachable> & refused")
    (run / "result.json").write_text(json.dumps(res))
    text = write_report(run).read_text()
    assert "IK &lt;unreachable&gt; &amp; refused" in text
    assert "<unreachable>" not in text
    assert _parse(run / "report.html").cells["status"] == ("failed", "failed")


def test_failed_behaviours_and_the_plane_are_listed(full_report) -> None:
    text = full_report[0].read_text()
    assert "<h3>Failures of behaviours (1)</h3>" in text
    assert "<td>4.0 s</td><td>Reconstruct.Touch.MoveAbove</td>" in text
    assert "refused: IK &lt;unreachable&gt;" in text
    assert "normal [0.000, 0.000, 1.000], 6000 inliers" in text


def test_the_point_clouds_are_listed_with_their_sizes(full_report) -> None:
    text = full_report[0].read_text()
    assert '<a href="clouds/support.ply">support.ply</a></td><td>6000</td>' in text
    assert '<a href="clouds/cable0_tactile.ply">cable0_tactile.ply</a></td><td>6</td>' in text


def test_not_a_record_is_refused_with_its_path(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no manifest.json"):
        write_report(tmp_path)


def test_format_value_units() -> None:
    assert format_value(0.00174, "mm") == "1.74 mm"
    assert format_value(0.5, "percent") == "50.0 %"
    assert format_value(False, "bool") == "wrong"
    assert format_value(None, "mm") == "-"


def test_cli_report_rebuilds_the_report(tmp_path: Path, capsys) -> None:
    run = build_record(tmp_path / "run")
    assert cabletouch(["report", str(run)]) == 0
    assert capsys.readouterr().out.strip() == str(run / "report.html")
    assert (run / "report.html").is_file()
    assert len(list((run / "figures").glob("*.png"))) == len(FIGURES)


def test_cli_report_names_a_folder_that_is_not_a_record(tmp_path: Path, capsys) -> None:
    assert cabletouch(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope" in err and "not a run record" in err


def test_a_killed_run_with_a_torn_last_line_still_gets_its_report(tmp_path: Path) -> None:
    run = build_record(tmp_path / "run", with_result=False)
    with open(run / "touches.jsonl", "a") as fh:
        fh.write('{"t": 99.0, "cable": 0, "decis')  # SIGKILL mid-line
    out = write_report(run)
    text = out.read_text()
    assert "touches.jsonl: 1 torn line(s) skipped" in text
    assert "incomplete record" in text
    page = _parse(out)
    assert "figures/touches_image.png" in page.images
    assert "<tr><td>cable</td><td>6</td></tr>" in text  # the 12 whole touches are counted
    assert "<tr><td>plane</td><td>6</td></tr>" in text
