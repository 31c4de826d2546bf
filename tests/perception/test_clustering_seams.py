"""Colour clusters: the blended seam of two touching cables goes back to them, and a
cable's edge put in another colour cluster goes back to its cable."""

from __future__ import annotations

import numpy as np

from perception.clustering import Clusters, give_blended_seams, give_edge_slivers

RED, BLUE, BLACK = (175, 35, 30), (30, 70, 170), (22, 22, 24)
SEAM = (80, 45, 85)  # a dark red-blue blend, as the renderer's shading gives at a seam


def _touching_pair_and_black():
    """A red bar on a blue bar (a 2-px seam of blend between them, wrongly in the black
    cluster) and a black bar apart: three clusters as HDBSCAN leaves them."""
    rgb = np.full((80, 200, 3), 200, np.uint8)
    red = np.zeros((80, 200), bool)
    blue = red.copy()
    black = red.copy()
    red[10:22, 20:180] = True
    blue[24:36, 20:180] = True
    seam = np.zeros_like(red)
    seam[22:24, 20:180] = True
    black[55:67, 20:180] = True
    rgb[red], rgb[blue], rgb[seam], rgb[black] = RED, BLUE, SEAM, BLACK
    centres = np.array([[90.0, 176.0, 159.0], [80.0, 147.0, 78.0], [33.0, 129.0, 127.0]])
    return rgb, Clusters([red, blue, black | seam], centres), seam, black


def test_the_seam_goes_to_the_two_cables_it_lies_between():
    rgb, clusters, seam, black = _touching_pair_and_black()
    out = give_blended_seams(clusters, rgb)
    assert np.array_equal(out.masks[2], black)  # the black cable keeps every pixel
    assert (out.masks[0] | out.masks[1])[seam].all()
    assert out.masks[0][22, 20:180].all()  # nearer red
    assert out.masks[1][23, 20:180].all()  # nearer blue
    assert not (out.masks[0] & out.masks[1]).any()  # still a partition


def test_a_black_cable_between_two_others_stays_black():
    """A black piece that touches both but has a black colour (an under-pass seen in
    a slit between two cables) is not a blend: it stays."""
    rgb, clusters, seam, black = _touching_pair_and_black()
    rgb[seam] = BLACK
    out = give_blended_seams(clusters, rgb)
    assert np.array_equal(out.masks[2], clusters.masks[2])


def test_two_clusters_are_left_as_they_are():
    rgb, clusters, _, _ = _touching_pair_and_black()
    two = Clusters(clusters.masks[1:], clusters.centres_lab[1:])
    out = give_blended_seams(two, rgb)
    assert all(np.array_equal(a, b) for a, b in zip(out.masks, two.masks, strict=True))


def _orange_with_a_red_edge():
    """An orange bar whose 2-px dark lower edge HDBSCAN put in the red cluster, and a
    red bar apart: two clusters."""
    orange = np.zeros((80, 200), bool)
    red = orange.copy()
    edge = orange.copy()
    orange[10:22, 20:180] = True
    edge[22:24, 30:170] = True
    red[50:62, 20:180] = True
    return Clusters([orange, red | edge], np.zeros((2, 3))), orange, red, edge


def test_a_sliver_along_another_cable_goes_to_that_cable():
    clusters, orange, red, edge = _orange_with_a_red_edge()
    out = give_edge_slivers(clusters)
    assert len(out) == 2
    assert np.array_equal(out.masks[0], orange | edge)  # the edge is the orange cable's
    assert np.array_equal(out.masks[1], red)  # the red cable keeps every pixel


def test_a_thin_cable_beside_another_stays():
    """A cable half as wide as the other, touching it along its length, is no sliver:
    the opening keeps it, so it stays in its own cluster."""
    clusters, orange, red, _ = _orange_with_a_red_edge()
    thin = np.zeros_like(orange)
    thin[22:28, 20:180] = True  # 6 px wide against 12, touching the orange bar
    two = Clusters([orange, red | thin], np.zeros((2, 3)))
    out = give_edge_slivers(two)
    assert np.array_equal(out.masks[1], red | thin)


def test_a_sliver_of_the_cable_itself_stays():
    """A thin piece attached to its own cable's body (a tapering tip) is not given away,
    even where it touches another cable."""
    clusters, orange, red, _ = _orange_with_a_red_edge()
    tip = np.zeros_like(orange)
    tip[60:62, 180:196] = True  # a 2-px tip on the red bar's end
    other = np.zeros_like(orange)
    other[62:74, 150:199] = True  # another cable right under the tip
    three = Clusters([orange | other, red | tip], np.zeros((2, 3)))
    out = give_edge_slivers(three)
    assert np.array_equal(out.masks[1], red | tip)


def test_the_repairs_leave_the_given_masks_as_they_were():
    """Both repairs move pixels in copies of their crops: the clusters they were given
    keep every pixel (the pipeline reads them no more, a caller may)."""
    rgb, clusters, _, _ = _touching_pair_and_black()
    before = [m.copy() for m in clusters.masks]
    moved = give_blended_seams(clusters, rgb)
    assert not all(np.array_equal(a, b) for a, b in zip(moved.masks, before, strict=True))
    assert all(np.array_equal(a, b) for a, b in zip(clusters.masks, before, strict=True))
    slivers, _, _, _ = _orange_with_a_red_edge()
    before = [m.copy() for m in slivers.masks]
    moved = give_edge_slivers(slivers)
    assert not all(np.array_equal(a, b) for a, b in zip(moved.masks, before, strict=True))
    assert all(np.array_equal(a, b) for a, b in zip(slivers.masks, before, strict=True))
