"""What segmentation gives and what a backend is: ``SegmentationResult``,
``SegmentationBackend``, the default prompt and the input check.

A backend turns an RGB-D image into a support-surface mask and a cable mask
(plus per-instance masks and boxes when it has them). The backends are built by
name in :mod:`perception.segmenters` (which also holds ``segment``); this module
imports none of them, so they can import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

DEFAULT_PROMPT = "shelf and cables"


@dataclass(frozen=True)
class SegmentationResult:
    """Masks of one image; boxes are ``(x0, y0, x1, y1)`` pixels, one per instance."""

    support_mask: np.ndarray  # (H, W) bool
    cable_mask: np.ndarray  # (H, W) bool
    instance_masks: list[np.ndarray] = field(default_factory=list)
    boxes: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    labels: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    @property
    def found_cable(self) -> bool:
        return bool(self.cable_mask.any())

    def obstacle_note(self) -> str:
        """Why cable pixels are missing, when most of what stood out was taken for obstacles.

        A backend that removes obstacles (regions wider than any cable: box tops,
        sheets) says how many pixels it removed in ``extra["obstacle_px"]``; when
        that is more than twice the cable pixels kept, the note names it (cables
        lying side by side without a gap form such a region too), else it is "".
        """
        removed = int(self.extra.get("obstacle_px", 0))
        if removed == 0 or removed <= 2 * int(np.count_nonzero(self.cable_mask)):
            return ""
        width = float(self.extra.get("obstacle_width_px", 0.0))
        return (
            f"{removed} px standing out from the support lie in regions wider than any "
            f"cable ({width:.0f} px) and were taken for obstacles (a box or a sheet; cables "
            "lying side by side without a gap cannot be told apart from one)"
        )


@runtime_checkable
class SegmentationBackend(Protocol):
    def segment(
        self,
        rgb: np.ndarray,
        depth_m: np.ndarray | None,
        K: np.ndarray,
        prompt: str = DEFAULT_PROMPT,
    ) -> SegmentationResult: ...


def check_rgbd(rgb: np.ndarray, depth_m: np.ndarray | None) -> None:
    """Validate image shapes; errors name the shapes."""
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {tuple(rgb.shape)}")
    if depth_m is not None:
        if depth_m.ndim != 2:
            raise ValueError(f"depth_m must have shape (H, W), got {tuple(depth_m.shape)}")
        if depth_m.shape != rgb.shape[:2]:
            raise ValueError(
                f"shape mismatch: rgb has shape {tuple(rgb.shape)} but depth_m "
                f"has shape {tuple(depth_m.shape)}"
            )
