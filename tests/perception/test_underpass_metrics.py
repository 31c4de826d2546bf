"""Hidden samples checked against instance labels (perception/underpass_metrics.py), on
label images drawn here: a cable cut by the one on top, as the photos' labels are."""

from __future__ import annotations

import numpy as np
import pytest

from perception.instance_metrics import score_instances
from perception.skeleton import skeletonize
from perception.underpass_metrics import MISS_KINDS, OFF_KINDS, score_underpasses

N = 200
HALF = 5  # half-width (px) of the drawn cables


def _labels(right_label: int) -> np.ndarray:
    """A horizontal cable (label 1 on the left of the crossing, ``right_label`` on the
    right) under a vertical one (label 2, on top: the lower one's label is cut)."""
    lab = np.zeros((N, N), np.uint8)
    lab[100 - HALF : 100 + HALF + 1, :100] = 1
    lab[100 - HALF : 100 + HALF + 1, 100:] = right_label
    lab[:, 100 - HALF : 100 + HALF + 1] = 2
    return lab


def _truths(lab: np.ndarray) -> tuple[list[np.ndarray], list[int]]:
    ids = [int(k) for k in np.unique(lab) if k > 0]
    skels = [skeletonize(lab == k) for k in ids]
    return [np.column_stack(np.nonzero(s)[::-1]) for s in skels], ids


def _predictions() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The horizontal cable traced on under the vertical one (hidden there), and the
    vertical one, both seen throughout."""
    u = np.arange(2.0, N - 2.0)
    horiz = np.column_stack([u, np.full_like(u, 100.0)])
    vert = horiz[:, ::-1].copy()
    hidden = np.abs(horiz[:, 0] - 100.0) <= HALF + 0.5
    return [horiz, vert], [hidden, np.zeros(len(vert), bool)]


def _score(lab: np.ndarray):
    lines, hidden = _predictions()
    truths, ids = _truths(lab)
    plain = score_instances(lines, truths, 3.0)
    return plain, score_underpasses(lines, hidden, truths, lab, ids, plain.matches, HALF, 3.0)


def test_a_hidden_span_that_joins_two_pieces_of_its_cable_agrees_with_the_labels():
    """The span under the top cable lies on its label and joins the lower cable's two
    pieces: scored by that check, the precision rises; the plain one is unchanged."""
    lab = _labels(right_label=1)
    plain, u = _score(lab)
    assert plain.count_right
    assert u.precision == pytest.approx(plain.precision, abs=1e-12)
    assert u.n_hidden == 2 * HALF + 1
    assert u.n_hidden_on_other == u.n_hidden  # every hidden sample is on the top cable
    assert (u.n_spans, u.n_spans_joined) == (1, 1)
    assert u.n_hidden_joined == u.n_hidden_agree == u.n_hidden
    # the cut skeleton stops about a half-width short of each side of the top cable
    assert u.n_hidden_on < u.n_hidden
    assert u.precision_checked > plain.precision
    assert u.off_all["other_label"] == u.n_hidden - u.n_hidden_on
    assert u.off_seen["other_label"] == 0
    assert u.off_seen["beside_cut"] > 0  # the visible samples before the cut skeleton's end
    assert u.off_all["background"] == 0
    assert sum(u.off_all.values()) == u.n_samples - u.n_on  # both predictions matched
    truths, _ = _truths(lab)
    n_gt = sum(len(t) for t in truths)
    assert sum(u.missed.values()) == round((1.0 - plain.coverage) * n_gt)
    assert u.missed["elsewhere"] == 0  # the skeletons curl only at the cut and the tips


def test_a_hidden_span_that_emerges_on_another_cable_does_not_join_the_right_pieces():
    """Same trace, but the labels say the piece right of the crossing is a third cable:
    the span is on another cable's label and still does not join the matched cable's
    pieces, so the check does not credit it."""
    lab = _labels(right_label=3)
    plain, u = _score(lab)
    assert (u.n_spans, u.n_spans_joined) == (1, 0)
    assert u.n_hidden_joined == u.n_hidden_agree == 0
    assert u.n_hidden_on_other > 0
    on_without_hidden = u.n_on - u.n_hidden_on
    assert u.precision_checked == pytest.approx(on_without_hidden / u.n_samples)
    assert u.precision_checked <= plain.precision


def test_off_kinds_are_a_partition_of_the_off_samples():
    lab = _labels(right_label=1)
    _, u = _score(lab)
    assert set(u.off_all) == set(OFF_KINDS) == set(u.off_seen)
    assert all(u.off_seen[k] <= u.off_all[k] for k in OFF_KINDS)
    assert set(u.missed) == set(MISS_KINDS)


def test_bad_input_is_named():
    lab = _labels(right_label=1)
    lines, hidden = _predictions()
    truths, ids = _truths(lab)
    m = [(0, 0), (1, 1)]
    with pytest.raises(ValueError, match="radius_px"):
        score_underpasses(lines, hidden, truths, lab, ids, m, float("nan"))
    with pytest.raises(ValueError, match="hidden array per prediction"):
        score_underpasses(lines, hidden[:1], truths, lab, ids, m, HALF)
    with pytest.raises(ValueError, match="labels must be 2-D"):
        score_underpasses(lines, hidden, truths, lab[..., None], ids, m, HALF)
