"""Colour clusters: the blended seam of two touching cables goes back to them."""

from __future__ import annotations

import numpy as np

from perception.clustering import Clusters, give_blended_seams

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
