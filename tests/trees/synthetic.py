"""A synthetic top-down RGB-D view of the fake cell's cable, partly under an occluder."""

from __future__ import annotations

import cv2
import numpy as np

from perception.segmentation import SegmentationResult
from robot.interfaces import RGBDFrame

W, H = 640, 480
K = np.array([[900.0, 0, 320.0], [0, 900.0, 240.0], [0, 0, 1]])
CAMERA = np.array([[1.0, 0, 0, 0.425], [0, -1.0, 0, 0.02], [0, 0, -1.0, 0.60], [0, 0, 0, 1]])


def project(points: np.ndarray) -> np.ndarray:
    Ti = np.linalg.inv(CAMERA)
    pc = points @ Ti[:3, :3].T + Ti[:3, 3]
    uv = pc[:, :2] / pc[:, 2:3]
    return uv * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]


class SyntheticCamera:
    """Draws the cable (red) on a grey support; an occluder box hides x in ``hidden_x``."""

    def __init__(self, cable, hidden_x=(0.41, 0.45), clock=None):
        self.cable, self.hidden_x, self.clock = cable, hidden_x, clock
        line = cable.line
        self.hidden = (line[:, 0] > hidden_x[0]) & (line[:, 0] < hidden_x[1])

    def connect(self): ...

    def close(self): ...

    def render(self):
        plane_z = self.cable.plane_z
        rgb = np.full((H, W, 3), 170, np.uint8)
        depth = np.full((H, W), CAMERA[2, 3] - plane_z, np.float32)
        cable_mask = np.zeros((H, W), np.uint8)
        uv = project(self.cable.line).round().astype(np.int32)
        width = max(1, int(round(2 * self.cable.radius * K[0, 0] / (CAMERA[2, 3] - plane_z))))
        cv2.polylines(cable_mask, [uv.reshape(-1, 1, 2)], False, 255, width)
        rgb[cable_mask > 0] = (200, 30, 30)
        depth[cable_mask > 0] -= 2 * self.cable.radius
        corners = np.array([[self.hidden_x[0], -0.2, plane_z], [self.hidden_x[1], 0.2, plane_z]])
        (u0, v0), (u1, v1) = project(corners).round().astype(int)
        box = np.zeros((H, W), bool)
        v0, v1 = sorted(np.clip([v0, v1], 0, H))
        u0, u1 = sorted(np.clip([u0, u1], 0, W))
        box[v0:v1, u0:u1] = True
        rgb[box] = (60, 90, 160)
        depth[box] = CAMERA[2, 3] - plane_z - 0.03
        cable_mask = (cable_mask > 0) & ~box
        support = ~box & ~cable_mask
        return rgb, depth, cable_mask, support

    def capture(self) -> RGBDFrame:
        rgb, depth, _, _ = self.render()
        return RGBDFrame(rgb, depth, K.copy(), CAMERA.copy(), 0.0)

    def segmenter(self, rgb, depth_m, K_, prompt):
        _, _, cable_mask, support = self.render()
        return SegmentationResult(support_mask=support, cable_mask=cable_mask)

    def ground_truth(self):
        c = self.cable
        return [
            {
                "centerline": c.line,
                "hidden": self.hidden,
                "endpoints": c.line[[0, -1]],
                "radius": c.radius,
            }
        ]
