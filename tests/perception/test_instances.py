"""Cable instances by topology: synthetic masks with known curves (hypothesis) and a
handful of real photos of the mBEST DLO set (skipped when the data set is absent)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from app.datasets import find_dataset, load_mbest_photo
from perception.instance_metrics import score_instances
from perception.instances import (
    CableInstances,
    InstanceParams,
    link_across_gaps,
    separate_instances,
)
from perception.pipeline import centerlines_from_mask
from perception.skeleton import radius_px, skeletonize
from perception.underpass_metrics import score_underpasses

H, W = 480, 640
WIDTH_PX = 9


def _cable(centre: np.ndarray, theta: float, bow: float, half: float = 210.0) -> np.ndarray:
    """A gently bowed cable (N, 2) (u, v) through ``centre`` along ``theta``."""
    s = np.linspace(-half, half, 400)
    d = np.array([np.cos(theta), np.sin(theta)])
    n = np.array([-d[1], d[0]])
    return centre + np.outer(s, d) + np.outer(bow * (1.0 - (s / half) ** 2), n)


def _crossing(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Points of polyline a closer than a cable width to polyline b (the crossing)."""
    d = np.linalg.norm(a[:, None, :] - b[None, ::4, :], axis=2).min(axis=1)
    near = a[d < WIDTH_PX]
    return near.mean(axis=0) if near.size else None


@st.composite
def scenes(draw):
    n = draw(st.integers(2, 4))
    base = draw(st.floats(0.0, np.pi))
    gaps = [draw(st.floats(np.deg2rad(15), np.deg2rad(90))) for _ in range(n - 1)]
    thetas = [base]
    for g in gaps:
        thetas.append(thetas[-1] + g)
    curves = []
    for t in thetas:
        c = np.array([draw(st.floats(220, 420)), draw(st.floats(160, 320))])
        curves.append(_cable(c, t, draw(st.floats(-25, 25))))
    return curves


def _well_posed(curves: list[np.ndarray]) -> bool:
    """Every crossing at 15-90 degrees (mod 180) between the cables' tangents there,
    crossings far apart, all inside the image, and every end clear of every crossing by
    60 px and by twice the length over which the two cables merge (``WIDTH_PX / sin``
    of the angle), so that each branch at a junction is long enough to have a direction.
    (A 15.1-degree crossing 60 px from an end was paired wrongly: its stub is mostly
    merge zone.)"""
    pts, clear, ends = [], [], np.vstack([[c[0], c[-1]] for c in curves])
    for c in curves:
        if (
            c[:, 0].min() < 10
            or c[:, 1].min() < 10
            or c[:, 0].max() > W - 10
            or c[:, 1].max() > H - 10
        ):
            return False
    for i in range(len(curves)):
        for j in range(i + 1, len(curves)):
            x = _crossing(curves[i], curves[j])
            if x is None:
                continue
            a, b = curves[i], curves[j]
            d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
            ia, ib = np.unravel_index(int(d.argmin()), d.shape)
            ta, tb = np.gradient(a, axis=0)[ia], np.gradient(b, axis=0)[ib]
            cos = abs(ta @ tb) / np.linalg.norm(ta) / np.linalg.norm(tb)
            ang = np.arccos(min(1.0, cos))
            if np.degrees(ang) < 15.0:
                return False
            pts.append(x)
            clear.append(max(60.0, 2.0 * WIDTH_PX / np.sin(ang)))
    if not pts:
        return False
    pts = np.asarray(pts)
    to_ends = np.linalg.norm(pts[:, None] - ends[None], axis=2).min(axis=1)
    far_ends = bool(np.all(to_ends > np.asarray(clear)))
    apart = all(
        np.linalg.norm(pts[i] - pts[j]) > 70
        for i in range(len(pts))
        for j in range(i + 1, len(pts))
    )
    return bool(far_ends and apart)


def _draw(curves: list[np.ndarray]) -> np.ndarray:
    mask = np.zeros((H, W), np.uint8)
    for c in curves:
        cv2.polylines(
            mask, [np.rint(c).astype(np.int32).reshape(-1, 1, 2)], False, 1, WIDTH_PX, cv2.LINE_AA
        )
    return mask > 0


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(scenes())
def test_crossing_cables_come_back_with_the_right_count_and_pairing(curves):
    """2-4 cables crossing at 15-90 degrees: one chain per cable, each along its own cable
    through every crossing (Hungarian pairing: coverage and precision at 3 px)."""
    assume(_well_posed(curves))
    mask = _draw(curves)
    inst = separate_instances(mask)
    assert len(inst) == len(curves)
    s = score_instances(inst.centerlines_px, curves, tol_px=3.0)
    assert s.coverage >= 0.97 and s.precision >= 0.97, (s.coverage, s.precision)
    for pi, ti in s.matches:  # each chain runs end to end of its own cable
        line, true = inst.centerlines_px[pi], curves[ti]
        ends = np.linalg.norm(line[[0, -1]] - true[[0, -1]], axis=1).max()
        ends_rev = np.linalg.norm(line[[-1, 0]] - true[[0, -1]], axis=1).max()
        assert min(ends, ends_rev) < 12.0


def test_a_gap_is_bridged_on_evidence_and_never_across_another_cable():
    """One cable cut by an occluder comes back as one cable of two pieces; a cut whose
    bridge would cross another visible cable stays two open ends."""
    a = _cable(np.array([320.0, 240.0]), 0.0, 0.0)
    mask = _draw([a])
    mask[:, 300:340] = False  # an occluder over the cable
    inst = separate_instances(mask)
    assert len(inst) == 2
    assert sorted(len(g) for g in link_across_gaps(inst, mask)) == [2]
    other = _draw([_cable(np.array([320.0, 240.0]), np.pi / 2, 0.0, half=150.0)])
    other[:, :316] = False
    other[:, 324:] = False  # a thin cable standing in the gap, across the bridge
    both = mask | other
    inst2 = separate_instances(both)
    groups = link_across_gaps(inst2, both)
    assert all(len(g) == 1 for g in groups), groups


def test_centrelines_stay_inside_the_image():
    """A cable leaving the image ends at the border, not past it."""
    a = _cable(np.array([320.0, 240.0]), 0.3, 0.0, half=400.0)
    inst = separate_instances(_draw([a]))
    assert len(inst) == 1
    line = inst.centerlines_px[0]
    assert line[:, 0].min() >= 0 and line[:, 1].min() >= 0
    assert line[:, 0].max() <= W - 1 and line[:, 1].max() <= H - 1


def test_a_cut_tip_ends_inside_the_cable():
    """A cable cut square (the skeleton forks into the corners there) ends on its
    centreline inside the mask, within one radius of the cut, never past it."""
    mask = np.zeros((H, W), bool)
    mask[230:251, 100:501] = True  # 21 px wide, cut square at u = 100 and u = 500
    inst = separate_instances(mask)
    assert len(inst) == 1
    line, r = inst.centerlines_px[0], inst.radius_px
    uv = np.rint(line).astype(int)
    assert mask[uv[:, 1], uv[:, 0]].all()
    assert np.abs(line[:, 1] - 240.0).max() < 1.0
    assert 100.0 < line[:, 0].min() < 100.0 + r
    assert 500.0 - r < line[:, 0].max() < 500.0


def test_empty_and_bad_masks():
    assert len(separate_instances(np.zeros((50, 60), bool))) == 0
    with pytest.raises(ValueError, match="2-D"):
        separate_instances(np.zeros((5, 5, 3), bool))
    with pytest.raises(ValueError, match="mode"):
        separate_instances(np.zeros((5, 5), bool), mode="other")
    assert isinstance(separate_instances(np.zeros((5, 5), bool)), CableInstances)
    assert centerlines_from_mask(None, np.zeros((40, 40), np.uint8)).message == "no cable found"


DATASET = find_dataset("mbest-dlo")
PHOTOS = ["S1/img0", "S1/img5", "S2/img0", "S2/img5", "S3/img0", "S3/img5"]


@pytest.mark.skipif(
    DATASET is None,
    reason="mbest-dlo data set not found beside the repository "
    "(shared/datasets) nor in CABLETOUCH_DATASETS",
)
@pytest.mark.parametrize("name", PHOTOS)
def test_real_photos_every_cable_separated(name):
    """Real photos, given the true union mask: every cable separated, >= 98.9 % of each
    labelled skeleton covered, >= 98.1 % of the output on the right cable (3 px), and
    >= 99.5 % of the samples the method says it sees (the labels hold only the cable on
    top at a crossing: the lower one's samples there are off its label). Checked against
    the labels instead, every span inferred under another cable joins two pieces of the
    right cable, no sample lies off every label, and the precision with hidden samples so
    checked is >= 99.5 %."""
    split, stem = name.split("/")
    photo = load_mbest_photo(DATASET / split / f"{stem}.jpg")
    masks = photo.cable_masks()
    skels = [skeletonize(m) for m in masks]
    truths = [np.column_stack(np.nonzero(sk)[::-1]) for sk in skels]
    res = centerlines_from_mask(photo.rgb, photo.union_mask, layers=True)
    s = score_instances(res.centerlines_px, truths, tol_px=3.0)
    assert s.count_right, (s.n_pred, s.n_true)
    assert s.coverage >= 0.989 and s.precision >= 0.981, (s.coverage, s.precision)
    under = [~res.visible_px(i) for i in range(len(res.centerlines_px))]
    seen = score_instances(res.centerlines_px, truths, 3.0, under).precision
    assert seen >= 0.995, seen
    ids = [int(k) for k in np.unique(photo.labels) if k > 0]
    radius = float(np.median([radius_px(m, sk) for m, sk in zip(masks, skels, strict=True)]))
    u = score_underpasses(
        res.centerlines_px, under, truths, photo.labels, ids, s.matches, radius, 3.0
    )
    assert u.n_spans_joined == u.n_spans, (u.n_spans_joined, u.n_spans)
    assert u.off_all["background"] == 0, u.off_all
    assert u.precision_checked >= 0.995, u.precision_checked


def _two_colour_crossing() -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """A red cable under a blue one, crossing at 60 degrees at (320, 240): rgb, mask and
    the two true curves (red first)."""
    red = _cable(np.array([320.0, 240.0]), 0.0, 0.0)
    blue = _cable(np.array([320.0, 240.0]), np.deg2rad(60.0), 0.0, half=200.0)
    rgb = np.full((H, W, 3), 20, np.uint8)
    for c, col in ((red, (200, 40, 30)), (blue, (30, 60, 210))):  # blue drawn on top
        pts = np.rint(c).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(rgb, [pts], False, col, WIDTH_PX, cv2.LINE_AA)
    return rgb, _draw([red, blue]), [red, blue]


def test_the_cable_under_a_crossing_is_flagged_hidden_there_only():
    """Two cables of different colours crossing: the lower one's samples under the
    upper one (about the upper one's width along it) are not visible, the upper one is
    seen throughout."""
    rgb, mask, (red, blue) = _two_colour_crossing()
    res = centerlines_from_mask(rgb, mask, layers=True)
    truths = [np.rint(c).astype(int) for c in (red, blue)]
    s = score_instances(res.centerlines_px, truths, tol_px=3.0)
    assert s.count_right and s.precision > 0.98
    by_truth = {t: i for i, t in s.matches}
    line_red, line_blue = (res.centerlines_px[by_truth[t]] for t in (0, 1))
    assert res.visible_px(by_truth[1]).all()
    spans = res.hidden_spans(by_truth[0])
    assert len(spans) == 1
    a, b = spans[0]
    hidden = line_red[a:b]
    assert np.linalg.norm(hidden - [320.0, 240.0], axis=1).max() < 2.0 * WIDTH_PX
    hidden_len = np.linalg.norm(np.diff(hidden, axis=0), axis=1).sum()
    under_width = WIDTH_PX / np.sin(np.deg2rad(60.0))  # the upper cable's width, along red
    assert 0.8 * under_width < hidden_len < 1.8 * under_width, hidden_len
    assert (~res.visible_px(by_truth[0])).sum() == b - a
    assert len(line_blue) == len(res.visible_px(by_truth[1]))
    plain = centerlines_from_mask(rgb, mask)  # without layers: every sample seen
    assert all(plain.visible_px(i).all() for i in range(len(plain.centerlines_px)))


def test_the_hidden_span_is_as_long_as_the_upper_cable_is_wide_not_the_median_cable():
    """A thin red cable under a thick blue one (and a second thin cable, so the median
    width is the thin one's): the red samples flagged hidden span the blue cable's own
    width, not the photo's median cable width."""
    thin, thick = 7, 17
    red = _cable(np.array([320.0, 240.0]), 0.0, 0.0)
    blue = _cable(np.array([320.0, 240.0]), np.pi / 2, 0.0, half=200.0)
    other = _cable(np.array([320.0, 420.0]), 0.0, 0.0, half=150.0)
    rgb = np.full((H, W, 3), 20, np.uint8)
    mask = np.zeros((H, W), np.uint8)
    for c, col, wid in (
        (red, (200, 40, 30), thin),
        (other, (200, 40, 30), thin),
        (blue, (30, 60, 210), thick),
    ):  # blue drawn on top
        pts = np.rint(c).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(rgb, [pts], False, col, wid, cv2.LINE_AA)
        cv2.polylines(mask, [pts], False, 1, wid, cv2.LINE_AA)
    res = centerlines_from_mask(rgb, mask > 0, layers=True)
    truths = [np.rint(c).astype(int) for c in (red, blue, other)]
    s = score_instances(res.centerlines_px, truths, tol_px=3.0)
    assert s.count_right, (s.n_pred, s.n_true)
    i_red = {t: i for i, t in s.matches}[0]
    spans = res.hidden_spans(i_red)
    assert len(spans) == 1
    a, b = spans[0]
    hidden_len = np.linalg.norm(np.diff(res.centerlines_px[i_red][a:b], axis=0), axis=1).sum()
    assert 0.8 * thick < hidden_len < 1.3 * thick, hidden_len


def _arc(centre_tip: np.ndarray, radius: float, th0: float, th1: float) -> np.ndarray:
    """An arc leaving ``centre_tip`` along +u at th = 0 and turning towards +v."""
    th = np.linspace(th0, th1, 400)
    return centre_tip + radius * np.column_stack([np.sin(th), 1.0 - np.cos(th)])


def _gap_scene(curves: list[np.ndarray], band: tuple[int, int]) -> np.ndarray:
    mask = _draw(curves)
    mask[:, band[0] : band[1]] = False  # an occluder
    return mask


def _linked_pairs(groups: list[list[int]]) -> set[frozenset[int]]:
    return {frozenset(k if k >= 0 else ~k for k in g) for g in groups if len(g) > 1}


def _chain_near(inst: CableInstances, point: tuple[float, float]) -> int:
    return int(np.argmin([np.linalg.norm(c - point, axis=1).min() for c in inst.centerlines_px]))


def test_curvature_continuity_decides_a_gap_that_direction_alone_pairs_wrongly():
    """A cable bending (radius 70 px) under an occluder 50 px wide comes out 21 px
    lower, heading down; a straight cable ends at the occluder's far edge right on the
    bending cable's tangent. By direction alone the straight one is the better
    continuation (it faces the bending end head-on; the true one is about 40 degrees
    off at each end); the bending end's own arc misses the straight end by about
    50 px / 70 px / 2 = 0.36 rad and reaches its true continuation: that is linked."""
    tip = np.array([300.0, 200.0])
    bending = _arc(tip, 70.0, -1.3, 2.3)
    straight = np.column_stack([np.linspace(300.0, 630.0, 300), np.full(300, 200.0)])
    mask = _gap_scene([bending, straight], (300, 350))
    inst = separate_instances(mask)
    assert len(inst) == 3
    left = _chain_near(inst, (290.0, 200.0))
    right = _chain_near(inst, (365.0, 235.0))
    other = _chain_near(inst, (450.0, 200.0))
    assert len({left, right, other}) == 3
    direction_only = InstanceParams(use_curvature=False)
    assert _linked_pairs(link_across_gaps(inst, mask, params=direction_only)) == {
        frozenset({left, other})
    }
    assert _linked_pairs(link_across_gaps(inst, mask)) == {frozenset({left, right})}


def test_a_gap_neither_direction_nor_curvature_decides_stays_open():
    """A straight end facing two straight ends in mirror image (10 degrees either side
    of its line, beyond an occluder 45 px wide), each as good by direction and by
    curvature: no link, three open ends for the pad."""
    a = np.column_stack([np.linspace(100.0, 300.0, 200), np.full(200, 240.0)])
    s = np.linspace(0.0, 200.0, 200)[:, None]
    ang = np.deg2rad(10.0)
    up = np.array([345.0, 240.0 - 45.0 * np.tan(ang)]) + s * [np.cos(ang), -np.sin(ang)]
    down = np.array([345.0, 240.0 + 45.0 * np.tan(ang)]) + s * [np.cos(ang), np.sin(ang)]
    mask = _gap_scene([a, up, down], (300, 345))
    inst = separate_instances(mask)
    assert len(inst) == 3
    for params in (InstanceParams(), InstanceParams(use_curvature=False)):
        assert _linked_pairs(link_across_gaps(inst, mask, params=params)) == set()
    one = _gap_scene([a, up], (300, 345))  # with one of them only: linked
    inst1 = separate_instances(one)
    assert len(_linked_pairs(link_across_gaps(inst1, one))) == 1


def test_one_cable_under_random_oblique_occluders_is_mostly_linked():
    """One cable (arcs of radius 60 px to straight) cut by an occluder band 15-60 px wide
    at any angle: most gaps are linked with curvature evidence too (it refuses some true
    ones, left open for the pad, but never more than a few beyond direction alone)."""
    rng = np.random.default_rng(1)
    scenes_tried, open_curv, open_dir = 0, 0, 0
    for _ in range(60):
        radius = rng.choice([60.0, 90.0, 150.0, 300.0, 1e5]) * rng.choice([-1, 1])
        th0 = rng.uniform(0, 2 * np.pi)
        s = np.linspace(-190.0, 190.0, 500)
        th = th0 + s / radius
        pts = np.column_stack([np.cumsum(np.cos(th)), np.cumsum(np.sin(th))]) * (380.0 / 499)
        pts += np.array([320.0, 240.0]) - pts[250]
        gap, ang = rng.uniform(15, 60), rng.uniform(0, 180.0)
        c = pts[250] + rng.uniform(-20, 20, 2)
        if pts.min() < 10 or pts[:, 0].max() > W - 10 or pts[:, 1].max() > H - 10:
            continue
        mask = _draw([pts])
        box = cv2.boxPoints(((float(c[0]), float(c[1])), (gap, 200.0), ang))
        occluder = np.zeros(mask.shape, np.uint8)
        cv2.fillPoly(occluder, [np.int32(box)], 1)
        mask &= occluder == 0
        inst = separate_instances(mask)
        if len(inst) != 2:
            continue
        scenes_tried += 1
        open_curv += len(link_across_gaps(inst, mask)) != 1
        direction_only = InstanceParams(use_curvature=False)
        open_dir += len(link_across_gaps(inst, mask, params=direction_only)) != 1
    assert scenes_tried >= 40
    assert open_curv <= 0.25 * scenes_tried, (open_curv, scenes_tried)
    assert open_curv <= open_dir + 5, (open_curv, open_dir)
