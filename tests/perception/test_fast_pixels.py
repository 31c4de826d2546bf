"""The vectorised pixel helpers give exactly what the whole-image operations they
replace give (the speed work of issue 11 keeps outputs bit-identical)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.masks import remove_small_components
from perception.pixels import nonzero_rc
from perception.skeleton_graph import _dilate_pixels, _neighbour_counts

SHAPES = [(1, 1), (1, 9), (9, 1), (7, 5), (64, 48), (120, 200)]


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("density", [0.0, 0.02, 0.3, 1.0])
def test_nonzero_rc_is_np_nonzero(shape, density):
    rng = np.random.default_rng(hash((shape, density)) % 2**32)
    a = rng.random(shape) < density
    for img in (a, a[::2, 1::3], a.astype(np.uint8) * 7):
        r, c = nonzero_rc(img)
        want = np.nonzero(img)
        assert r.dtype == want[0].dtype and np.array_equal(r, want[0])
        assert np.array_equal(c, want[1])


def test_nonzero_rc_refuses_other_than_2d():
    with pytest.raises(ValueError, match="2-D"):
        nonzero_rc(np.zeros(5, bool))


@pytest.mark.parametrize("shape", SHAPES)
def test_neighbour_counts_are_the_ring_filter_at_those_pixels(shape):
    rng = np.random.default_rng(shape[0] * 1000 + shape[1])
    m = rng.random(shape) < 0.4
    ring = np.array([[1, 1, 1], [1, 0, 1], [1, 1, 1]], np.float32)
    full = cv2.filter2D(m.astype(np.float32), -1, ring, borderType=cv2.BORDER_CONSTANT)
    rows, cols = np.nonzero(np.ones(shape, bool))  # every pixel, the borders included
    got = _neighbour_counts(m, rows, cols)
    assert np.array_equal(got.reshape(shape), full.astype(np.uint8))


@pytest.mark.parametrize("radius", [1, 3, 6])
@pytest.mark.parametrize("density", [0.0005, 0.01, 0.2])
def test_dilate_pixels_is_cv2_dilate(radius, density):
    rng = np.random.default_rng(radius * 100 + int(1e4 * density))
    shape = (90, 130)
    src = rng.random(shape) < density
    src[0, 0] = src[-1, -1] = src[0, -1] = True  # corners: the stamp is clipped
    for kernel in (
        cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2),
        np.triu(np.ones((2 * radius + 1,) * 2, np.uint8)),  # not symmetric: reflected
    ):
        want = cv2.dilate(src.astype(np.uint8), kernel)
        got = _dilate_pixels(shape, *np.nonzero(src), kernel)
        assert got.dtype == np.uint8 and np.array_equal(got, want)


@pytest.mark.parametrize("min_area", [1, 5, 40])
def test_remove_small_components_drops_exactly_the_small_ones(min_area):
    rng = np.random.default_rng(min_area)
    m = cv2.dilate((rng.random((80, 120)) < 0.01).astype(np.uint8), np.ones((3, 3), np.uint8))
    m[10:20, 10:60] = 1  # one large piece
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    want = np.isin(labels, 1 + np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_area))
    got = remove_small_components(m > 0, min_area)
    assert got.dtype == bool and np.array_equal(got, want)
    assert 0 < got.sum() <= m.sum()


def test_upsampled_window_is_the_window_of_the_full_resize():
    from perception.segment_classical import _upsampled_window

    rng = np.random.default_rng(11)
    for _ in range(200):
        h4, w4 = (int(x) for x in rng.integers(3, 50, 2))
        coarse = (rng.random((h4 // 3 + 1, w4 // 3 + 1)) * 4).astype(np.float32)
        labels = cv2.resize(coarse, (w4, h4), interpolation=cv2.INTER_NEAREST).astype(np.int32)
        W, H = 4 * w4, 4 * h4
        x0, x1 = sorted(int(v) for v in rng.integers(0, W + 1, 2))
        y0, y1 = sorted(int(v) for v in rng.integers(0, H + 1, 2))
        if x1 == x0 or y1 == y0:
            continue
        k = int(rng.integers(0, 4))
        full = cv2.resize((labels == k).astype(np.float32), (W, H), interpolation=cv2.INTER_LINEAR)
        got = _upsampled_window(labels, k, (W, H), (x0, y0, x1, y1))
        assert np.array_equal(got, full[y0:y1, x0:x1])


@pytest.mark.parametrize("seed", range(6))
def test_hysteresis_keeps_exactly_the_weak_pieces_holding_a_strong_pixel(seed):
    from perception.segment_classical import ClassicalSegmenter

    rng = np.random.default_rng(seed)
    weak = rng.random((70, 110)) < 0.45  # many pieces, 8-connected through corners too
    strong = weak & (rng.random(weak.shape) < 0.01 * (seed + 1))
    n, labels = cv2.connectedComponents(weak.astype(np.uint8), connectivity=8)
    want = np.isin(labels, np.unique(labels[strong])) & weak
    got = ClassicalSegmenter._hysteresis(strong, weak)
    assert got.dtype == bool and np.array_equal(got, want)
    assert not ClassicalSegmenter._hysteresis(np.zeros_like(weak), weak).any()


@pytest.mark.parametrize(
    "ref", [(0, 0, 0), (255, 255, 255), (12.5, 200.4, 128), (127.5, 3.2, 250.6)]
)
def test_delta_e_squared_is_the_squared_absolute_difference(ref):
    from perception.segment_classical import ClassicalSegmenter

    lab = np.random.default_rng(5).integers(0, 256, (40, 60, 3)).astype(np.uint8)
    r = np.round(np.asarray(ref, float))
    want = ((lab.astype(np.float64) - r) ** 2).sum(axis=2).astype(np.float32)
    got = ClassicalSegmenter._delta_e_squared(lab, np.asarray(ref, float))
    assert got.dtype == np.float32 and np.array_equal(got, want)


@pytest.mark.parametrize("cut_radius", [1, 2, 5, 8])
@pytest.mark.parametrize("n_junctions", [0, 1, 12, 60, 500])
def test_junction_regions_are_the_labelled_dilation(cut_radius, n_junctions):
    """The regions around junction pixels, found from the pixels' offsets, are the
    pieces of the labelled dilation (up to the labels' order), with the same centroids;
    junctions at the image's edge (the disks cut there) included."""
    from perception.skeleton_graph import _junction_regions

    rng = np.random.default_rng(cut_radius * 1000 + n_junctions)
    shape = (70, 90)
    junction = np.zeros(shape, bool)
    junction[rng.integers(0, shape[0], n_junctions), rng.integers(0, shape[1], n_junctions)] = True
    if n_junctions:
        junction[0, 3] = junction[0, 3 + 2 * cut_radius + 2] = True  # disks touching off-image
        junction[-1, -1] = True
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * cut_radius + 1,) * 2)
    n, want = cv2.connectedComponents(cv2.dilate(junction.astype(np.uint8), disk), connectivity=8)
    got, cents = _junction_regions(junction, cut_radius)
    assert got.dtype == np.int32 and cents.shape == (n - 1, 2)
    assert np.array_equal(got > 0, want > 0)
    pairs = np.unique(np.column_stack([want[want > 0], got[want > 0]]), axis=0)
    assert len(pairs) == n - 1 and len(np.unique(pairs[:, 1])) == n - 1  # one to one
    for old, new in pairs:
        rr, cc = np.nonzero(want == old)
        assert np.array_equal(cents[new - 1], [rr.mean(), cc.mean()])


@pytest.mark.parametrize("kernel_px", [2, 3, 5, 7, 9])
def test_blur_mask_is_the_float_gaussian_threshold(kernel_px):
    """The integer blur of a 0/1 mask thresholds exactly where the float32 Gaussian
    blur does (sizes 3-7: OpenCV's taps are fractions over a power of two)."""
    from perception.masks import blur_mask

    rng = np.random.default_rng(kernel_px)
    m = cv2.dilate((rng.random((90, 130)) < 0.03).astype(np.uint8), np.ones((3, 3), np.uint8))
    m[:, :4] = 1  # the image edge (reflected there)
    k = kernel_px | 1
    want = cv2.GaussianBlur(m.astype(np.float32), (k, k), 0) > 0.5
    got = blur_mask(m > 0, kernel_px)
    assert got.dtype == bool and np.array_equal(got, want)
    assert 0 < got.sum() < got.size


def test_remove_small_components_takes_a_0_1_mask_too():
    m = np.zeros((20, 30), np.uint8)
    m[2:4, 2:4] = 1  # 4 px
    m[10:18, 5:25] = 1  # 160 px
    got = remove_small_components(m, 10)
    assert got.sum() == 160 and not got[2:4, 2:4].any()


def test_step_lengths_and_end_pose_are_the_float_computation():
    """Integer paths read their step lengths from a table: the same floats as
    ``norm(diff(path.astype(float)))``, and the same end poses."""
    from perception.skeleton_graph import _Branch, _end_pose, _step_lengths

    rng = np.random.default_rng(3)
    steps = rng.integers(-1, 2, size=(400, 2))
    steps[::37] = rng.integers(-2, 3, size=steps[::37].shape)  # a few 2 px steps
    path = np.cumsum(steps, axis=0) + 500
    want = np.linalg.norm(np.diff(path.astype(float), axis=0), axis=1)
    assert np.array_equal(_step_lengths(path), want)
    assert _Branch(path, [-1, -1], _step_lengths(path)).length == float(want.sum())
    far = path.copy()
    far[200:] += 7  # a 7 px jump: the float computation
    assert np.array_equal(_step_lengths(far), np.linalg.norm(np.diff(far * 1.0, axis=0), axis=1))
    for end in (0, 1):
        for direction_px in (0.5, 10.0, 1e4):
            p = path.astype(float) if end == 1 else path[::-1].astype(float)
            s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
            d = p[-1] - p[np.searchsorted(s, max(0.0, s[-1] - direction_px))]
            n = np.linalg.norm(d)
            tip, u = _end_pose(path, end, direction_px)
            assert np.array_equal(tip, p[-1]) and np.array_equal(u, d / n if n > 0 else 0 * d)
            tip_f, u_f = _end_pose(path.astype(float), end, direction_px)
            assert np.array_equal(tip_f, tip) and np.array_equal(u_f, u)
    tip, u = _end_pose(path[:1], 0, 5.0)
    assert np.array_equal(tip, path[0]) and not u.any()


def test_steps_of_paths_are_each_paths_step_lengths():
    """The step lengths of many paths read in one pass are each path's own, for single
    pixels, paths with 2 px steps and a path with a longer jump (then path by path)."""
    from perception.skeleton_graph import _step_lengths, _steps_of_paths

    rng = np.random.default_rng(5)
    paths = [np.cumsum(rng.integers(-1, 2, size=(n, 2)), axis=0) + 50 for n in (1, 2, 7, 40)]
    paths.append(np.array([[3, 3], [5, 5], [6, 4]]))  # a 2 px diagonal step
    paths.append(np.array([[9, 9]]))
    for group in (paths, [*paths, np.array([[0, 0], [0, 7]])], []):
        got = _steps_of_paths(group)
        assert len(got) == len(group)
        for p, g in zip(group, got, strict=True):
            want = _step_lengths(p)
            assert g.dtype == want.dtype and np.array_equal(g, want)


def test_raster_order_of_all_paths_at_once_is_each_paths_own():
    """The paths' first pixels found in one pass give the order and orientation the
    path-by-path argmin gave (single pixels, a pixel repeated, a first pixel at either
    end or inside a path)."""
    from perception.skeleton_graph import _raster_ordered

    def one_by_one(paths, width):
        keyed = []
        for p in paths:
            flat = p[:, 0].astype(np.int64) * width + p[:, 1]
            i = int(np.argmin(flat))
            if p.shape[0] > 1 and i == 0 and (p[1] != p[0]).any():
                p = p[::-1]
            elif 0 < i < p.shape[0] - 1:
                s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
                if s[i] < s[-1] - s[i]:
                    p = p[::-1]
            keyed.append((int(flat[i]), p))
        keyed.sort(key=lambda kp: kp[0])
        return [p for _, p in keyed]

    rng = np.random.default_rng(7)
    paths = [np.cumsum(rng.integers(-1, 2, size=(n, 2)), axis=0) + 40 * n for n in (3, 9, 30)]
    paths += [np.array([[5, 5]]), np.array([[2, 2], [2, 2]]), np.array([[8, 1], [7, 2], [8, 3]])]
    paths += [np.array([[1, 30], [1, 31], [1, 30]])]  # the first pixel twice
    got, want = _raster_ordered(paths, 500), one_by_one(paths, 500)
    assert len(got) == len(want) and _raster_ordered([], 500) == []
    assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))


def test_row_norms_are_numpys_norms():
    """The lengths of 2-D vectors computed elementwise are numpy's norms over the last
    axis, bit for bit (any magnitude, a matrix of differences, an empty array)."""
    from perception.pixels import row_norms

    rng = np.random.default_rng(11)
    with np.errstate(over="ignore", under="ignore"):
        for scale in (1e-200, 1e-3, 1.0, 640.0, 1e155, 1e200):
            x = rng.normal(size=(500, 2)) * scale
            assert np.array_equal(row_norms(x), np.linalg.norm(x, axis=1))
    y = rng.normal(size=(30, 40, 2))
    assert np.array_equal(row_norms(y), np.linalg.norm(y, axis=2))
    assert row_norms(np.zeros((0, 2))).shape == (0,)
    ints = rng.integers(-9, 9, size=(20, 2))
    assert np.array_equal(row_norms(ints), np.linalg.norm(ints, axis=1))


def test_walks_with_corners_found_at_once_are_those_shortcut_changes():
    """The walks found to have a corner in one pass are those :func:`_shortcut` would
    change; three pixels running across two walks are no corner."""
    from perception.skeleton_graph import _shortcut, _with_corners

    straight = np.array([[5, c] for c in range(6)])
    stair = np.array([[0, 0], [0, 1], [1, 1], [1, 2], [2, 2]])  # corners at (0, 1), (1, 2)
    hook = np.array([[9, 0], [9, 1], [9, 2]])
    walks = [straight, np.array([[4, 4]]), stair, hook, straight[::-1], np.array([[8, 1], [9, 1]])]
    walks.insert(4, np.array([[10, 2], [10, 3], [10, 4]]))  # after hook: corners across two
    found = _with_corners(walks)
    assert found == [k for k, w in enumerate(walks) if _shortcut(w).shape != w.shape] == [2]
    assert _with_corners([]) == [] and _with_corners([hook[:2]]) == []


def test_hermite_bridge_is_the_cubic_hermite_expression():
    """The bridge summed from one stacked product is the four-term Hermite expression,
    bit for bit (short and long chords, ends a pixel apart)."""
    from perception.skeleton_graph import _hermite

    rng = np.random.default_rng(17)
    for _ in range(200):
        pa, pb = rng.integers(0, 400, size=(2, 2)).astype(float)
        if rng.random() < 0.1:
            pb = pa + rng.integers(-1, 2, size=2)
        da, db = rng.normal(size=(2, 2))
        da, db = da / np.linalg.norm(da), db / np.linalg.norm(db)
        chord = float(np.linalg.norm(pb - pa))
        t = np.linspace(0.0, 1.0, max(2, int(np.ceil(chord)) + 1))[1:-1, None]
        t2, t3 = t**2, t**3
        m0, m1 = da * chord, -db * chord
        want = (2 * t3 - 3 * t2 + 1) * pa + (t3 - 2 * t2 + t) * m0
        want = want + (-2 * t3 + 3 * t2) * pb + (t3 - t2) * m1
        assert np.array_equal(_hermite(pa, da, pb, db), want)


def test_bounding_box_is_the_pixels_extent():
    """The bounding box (OpenCV's on a contiguous bool mask, reductions on a crop or a
    0/1 mask) is the extent of the pixels, None for an empty mask."""
    from perception.pixels import bounding_box

    rng = np.random.default_rng(19)
    for density in (0.0, 1e-4, 0.01, 0.5):
        m = rng.random((120, 170)) < density
        m[rng.integers(0, 120), rng.integers(0, 170)] = density > 0
        for image in (m, m[7:100, 3:150], m.astype(np.uint8)):
            rows, cols = np.nonzero(image)
            want = (rows.min(), cols.min(), rows.max(), cols.max()) if rows.size else None
            assert bounding_box(image) == want
    edge = np.zeros((5, 6), bool)
    edge[4, 5] = edge[0, 0] = True
    assert bounding_box(edge) == (0, 0, 4, 5)


def test_junction_groups_cut_by_the_edge_are_split_by_their_window(monkeypatch):
    """A group of disks cut by the image's edge is labelled on its own window: with
    every offset taken as touching, the disks along the edge still come apart."""
    import perception.skeleton_graph as sg

    shape = (40, 120)
    junction = np.zeros(shape, bool)
    junction[0, [5, 30, 33, 80]] = True  # along the top edge: every disk cut
    junction[7, 12] = True  # near (0, 5) but apart: one group by the table, two pieces
    junction[-1, 60] = True
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
    n, want = cv2.connectedComponents(cv2.dilate(junction.astype(np.uint8), disk), connectivity=8)
    monkeypatch.setattr(sg, "_touch_table", lambda r: np.ones((4 * r + 3,) * 2, bool))
    got, cents = sg._junction_regions(junction, 3)
    assert n - 1 == 5 and cents.shape == (5, 2)
    pairs = np.unique(np.column_stack([want[want > 0], got[want > 0]]), axis=0)
    assert len(pairs) == 5 and len(np.unique(pairs[:, 1])) == 5
    for old, new in pairs:
        rr, cc = np.nonzero(want == old)
        assert np.array_equal(cents[new - 1], [rr.mean(), cc.mean()])


def _shortcut_reference(path: np.ndarray) -> np.ndarray:
    """The shortcut as first written: a walk over every pixel."""
    if path.shape[0] < 3:
        return path
    skip = np.abs(path[2:] - path[:-2]).max(axis=1) <= 1
    keep = np.ones(path.shape[0], dtype=bool)
    last_kept = 0
    for i in range(1, path.shape[0] - 1):
        if skip[i - 1] and np.abs(path[i + 1] - path[last_kept]).max() <= 1:
            keep[i] = False
        else:
            last_kept = i
    return path[keep]


@pytest.mark.parametrize("seed", range(8))
def test_shortcut_is_the_pixel_by_pixel_walk(seed):
    from perception.skeleton_graph import _shortcut

    rng = np.random.default_rng(seed)
    shrunk = 0
    for _ in range(30):
        steps = rng.integers(-1, 2, size=(int(rng.integers(1, 60)), 2))
        steps[rng.random(len(steps)) < 0.3] = [0, 1]  # staircases with corners to cut
        path = np.cumsum(np.vstack([[[40, 40]], steps]), axis=0)
        want = _shortcut_reference(path)
        got = _shortcut(path)
        assert got.dtype == want.dtype and np.array_equal(got, want)
        shrunk += got.shape[0] < path.shape[0]
    assert shrunk >= 5  # corners were cut


@pytest.mark.parametrize("diameter", [3, 5, 9, 21, 27, 35, 41])
@pytest.mark.parametrize("density", [0.0, 0.002, 0.05, 1.0])
def test_dilate_mask_is_cv2_dilate(diameter, density):
    """An ellipse's dilation as nested 1-D passes (its centred rectangles) is OpenCV's,
    to the pixel, the image's edges included; other kernels go to OpenCV as they are."""
    from perception.pixels import centred_rectangles, dilate_mask

    rng = np.random.default_rng(diameter * 10 + int(1e3 * density))
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (diameter, diameter))
    assert centred_rectangles(disk) is not None
    assert centred_rectangles(np.pad(disk, 4)) == centred_rectangles(disk)
    padded = np.pad(disk, 4)  # empty rows and columns around it
    wide = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (diameter + 10, diameter))
    for shape in ((1, 1), (7, 50), (60, 9), (97, 131)):
        m = (rng.random(shape) < density).astype(np.uint8)
        m[rng.integers(0, shape[0]), 0] = density > 0  # a pixel on the edge
        for kernel in (disk, padded, wide, np.ones((3, diameter), np.uint8)):
            got = dilate_mask(m, kernel)
            assert got.dtype == np.uint8 and np.array_equal(got, cv2.dilate(m, kernel))
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (diameter, diameter))
    assert centred_rectangles(cross) == [(diameter, 1), (1, diameter)]
    ring = disk.copy()
    ring[diameter // 2, diameter // 2] = 0  # no union of centred rectangles
    m = (rng.random((40, 40)) < 0.05).astype(np.uint8)
    for kernel in (cross, ring):
        assert np.array_equal(dilate_mask(m, kernel), cv2.dilate(m, kernel))
    assert centred_rectangles(ring) is None
    assert centred_rectangles(np.ones((4, 5), np.uint8)) is None


@pytest.mark.parametrize("shape", [(1, 1), (1, 40), (33, 1), (64, 48), (131, 97)])
@pytest.mark.parametrize("density", [0.0, 0.001, 0.01, 0.05, 0.3, 1.0])
def test_components_with_stats_are_opencvs(shape, density):
    """The labels and stats of a few pieces (each its own rectangle and count) and of a
    sparse mask (from its set pixels) are OpenCV's, the background's row included;
    other masks get OpenCV's own."""
    from perception.pixels import components_with_stats

    rng = np.random.default_rng(shape[0] * 7 + int(1e3 * density))
    m = rng.random(shape) < density
    if density >= 0.05:
        m = cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0  # pieces
    few = np.zeros(shape, bool)
    few[:: max(1, shape[0] // 3), :] = True  # a few pieces, one touching the bottom edge
    few[-1, -1] = True
    for image in (m, m.astype(np.uint8), m[:, ::-1], few, ~few):
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            np.ascontiguousarray(image, dtype=np.uint8), connectivity=8
        )
        got = components_with_stats(image)
        assert got[0] == n
        assert got[1].dtype == labels.dtype and np.array_equal(got[1], labels)
        assert got[2].dtype == stats.dtype and np.array_equal(got[2], stats)


@pytest.mark.parametrize("shape", [(1, 1), (7, 5), (120, 200), (720, 1280)])
@pytest.mark.parametrize("density", [0.0, 1e-5, 0.01, 1.0])
def test_bounding_rect_is_cv2_bounding_rect(shape, density):
    """On crops (OpenCV's scan) and whole frames (row and column reductions), contiguous
    or not, empty or not: OpenCV's rectangle."""
    from perception.pixels import bounding_rect

    rng = np.random.default_rng(int(1e6 * density) + shape[0])
    m = rng.random(shape) < density
    if density == 1e-5 and shape[0] > 7:
        m[shape[0] // 3, -1] = m[-2, shape[1] // 4] = True  # a few far-apart pixels
    for img in (m, m[:, ::-1], m[1:, :-1]):
        want = cv2.boundingRect(np.ascontiguousarray(img).astype(np.uint8))
        assert bounding_rect(img) == tuple(want)


def test_union_of_is_numpys_logical_or_reduce():
    from perception.pixels import union_of

    rng = np.random.default_rng(2)
    masks = [rng.random((30, 40)) < d for d in (0.0, 0.1, 0.5)]
    for k in (1, 2, 3):
        got, want = union_of(masks[:k]), np.logical_or.reduce(masks[:k])
        assert got.dtype == want.dtype == bool and np.array_equal(got, want)
        assert got is not masks[0] and not np.shares_memory(got, masks[0])
    as_u8 = [m.astype(np.uint8) * 3 for m in masks]
    assert np.array_equal(union_of(as_u8), np.logical_or.reduce(as_u8))
