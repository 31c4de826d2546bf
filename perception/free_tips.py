"""Free cable tips: a traced chain that ends in plain view on the support ends at the cut.

The skeleton tracer (:mod:`perception.skeleton_graph`) carries a free end of the
skeleton straight on to the tip of the mask, and the mask reaches past the
cable's cut face (the face's top edge, seen at an angle, lies beyond its foot),
so a cable's model overshot its true end by about a radius: 2-6 mm in the case
studies, the largest deviation of each. A chain end whose surroundings ahead lie
at the support's height (a radius at most, on 90 % of the samples
from 0.75 to 5 half-widths ahead) is such a free
tip, and is cut back to where the cable is half a radius thick
(:func:`perception.instances.clip_tips`, as the 2-D path does). An end ahead of
which there is something higher (an occluder, another cable over it), no depth,
or the image border is left as it is: the cable goes on there, out of sight, and
the tactile exploration starts from that end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.deprojection import deproject_pixels
from perception.instances import InstanceParams, clip_tips, line_end
from perception.pixels import row_norms
from perception.plane import Plane
from perception.skeleton_graph import SkeletonTrace

SUPPORT_HEIGHT_RADII = 1.0  # ahead of a free tip: no higher than this over the support
FREE_FRACTION = 0.9  # of the samples ahead that must read so
AHEAD_HALF_WIDTHS = (0.75, 5.0)  # how far ahead of the tip the samples lie
AHEAD_SAMPLES = 13
SIDE_HALF_WIDTHS = 1.0  # and this far either side of the tip's line
MAX_CUT_HALF_WIDTHS = 1.5  # a free tip is cut back by this much arc at most
MIN_CHAIN_HALF_WIDTHS = 8.0  # shorter chains (fragments) are left whole


@dataclass(frozen=True)
class TipView:
    """What tells a free tip: the frame's depth (m; None: no depth, nothing is cut), the
    intrinsics, the camera pose (world), the support plane and the cable radius (m)."""

    depth_m: np.ndarray | None
    K: np.ndarray
    pose: np.ndarray
    plane: Plane
    radius_m: float


def tip_is_free(chain_px: np.ndarray, at_start: bool, view: TipView, half_width_px: float) -> bool:
    """Whether the end of ``chain_px`` ((N, 2) ``(u, v)``; its first sample when
    ``at_start``) lies in plain view on the support: the depth on three lines from
    0.75 to 5 half-widths ahead of it (on its line and one half-width either side)
    reads the support's height (see the module doc). The foot of an occluder's wall
    reads low too, hence the samples reaching up to 5 half-widths; a cable crossing
    over the end lies right at the tip, hence the first ones so near."""
    if view.depth_m is None:
        return False
    tip, out = line_end(np.asarray(chain_px, float), not at_start, 2.0 * half_width_px)
    if not out.any():
        return False
    side = np.array([-out[1], out[0]])
    along = np.linspace(*AHEAD_HALF_WIDTHS, AHEAD_SAMPLES) * half_width_px
    across = np.array([-1.0, 0.0, 1.0]) * SIDE_HALF_WIDTHS * half_width_px
    ahead = (tip + along[:, None, None] * out + across[None, :, None] * side).reshape(-1, 2)
    h, w = view.depth_m.shape
    inside = (
        (ahead[:, 0] >= 0) & (ahead[:, 1] >= 0) & (ahead[:, 0] <= w - 1) & (ahead[:, 1] <= h - 1)
    )
    if not inside.all():
        return False  # the cable may go on out of the image
    d = deproject_pixels(ahead, view.depth_m, view.K, view.pose, view.plane)
    height = view.plane.signed_distance(d.points)
    support = ~d.from_plane & (np.abs(height) <= SUPPORT_HEIGHT_RADII * view.radius_m)
    return bool(support.mean() >= FREE_FRACTION)


def clip_free_tips(
    trace: SkeletonTrace,
    mask: np.ndarray,
    view: TipView,
    half_width_px: float,
    params: InstanceParams | None = None,
) -> SkeletonTrace:
    """``trace`` with each chain's free tips (:func:`tip_is_free`) cut back to where
    the cable is ``params.tip_inset_radii`` half-widths thick, by
    ``MAX_CUT_HALF_WIDTHS`` at most; other ends, and chains shorter than
    ``MIN_CHAIN_HALF_WIDTHS``, unchanged."""
    p = params or InstanceParams()
    chains, bridged = [], []
    for chain, flags in zip(trace.chains, trace.bridged, strict=True):
        long_enough = bool(
            len(chain) >= 2
            and row_norms(np.diff(chain, axis=0)).sum() >= MIN_CHAIN_HALF_WIDTHS * half_width_px
        )
        ends = (
            long_enough and tip_is_free(chain, True, view, half_width_px),
            long_enough and tip_is_free(chain, False, view, half_width_px),
        )
        if any(ends):
            cut = MAX_CUT_HALF_WIDTHS * half_width_px
            chain, flags = clip_tips(
                chain, flags, mask, half_width_px, p, ends=ends, max_cut_px=cut
            )
        chains.append(chain)
        bridged.append(flags)
    return SkeletonTrace(chains, bridged, trace.crossings)
