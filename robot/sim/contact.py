"""Tactile contact model of the simulated SUNTouch pad: deformation map and voltages.

Deformation. The pad's contact face (``PadGeometry.size``, centred on the pad
frame's origin, z pointing away from the surface) is sampled on a grid of
``subsamples`` x ``subsamples`` points per taxel cell. Through every sample a
line along the pad's z axis is intersected, in closed form, with every
*touchable* surface: the support plane's top face (inside its rectangle),
each cable and connector as a union of spheres of its radius centred on its
<= 1 mm centreline samples (found with a ``scipy`` cKDTree built once), and
the boxes of *solid* occluders (slab test). See-through occluders (paper,
cloth) are ignored. The local indentation at a sample is how far the
highest such surface lies above the undeformed face, clipped to
``[0, elastomer_thickness]`` (the elastomer saturates).

Elastic spreading. A taxel reads a Gaussian-weighted mean of the local
indentation around its centre, ``T_ij = sum_m w_ijm I_m / sum_m w_ijm`` with
``w = exp(-d**2 / (2 spread_sigma**2))`` over the pad's samples (default
sigma 2 mm, half the pitch): a flat press gives a uniform map, a cable
between two rows shows in both, and nothing ever exceeds the thickness.

Voltages. Each phototransistor reads ``v = v_rest - gain * deformation`` plus
Gaussian noise, then a 12-bit ADC over 0-3.3 V. ``VoltageModel`` keeps the
*true* per-taxel calibration (rest voltage 2.0-2.5 V, gain 500 V/m with a few
% spread, so 3 mm stays above 0.4 V) apart from the *nominal* one the
application is told (the true gains with a 1 % calibration error): the app
maps bias-free volts to metres with ``deformation = -volts * scale_m_per_v``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from robot.sim.world import World

ADC_BITS = 12
ADC_V_REF = 3.3
#: a surface this far in front of the pad's face cannot touch it, whatever the rounding
_CLEAR_M = 1e-9


@dataclass(frozen=True)
class PadGeometry:
    """Taxel layout of the pad (pad frame: x along the rows, y along the columns)."""

    rows: int = 6
    cols: int = 2
    pitch: float = 0.004
    elastomer_thickness: float = 0.003
    size: tuple[float, float] | None = None  # contact face (x, y); default rows*pitch x cols*pitch
    spread_sigma: float = 0.002
    subsamples: int = 3

    def __post_init__(self) -> None:
        if self.rows < 1 or self.cols < 1:
            raise ValueError(f"PadGeometry rows and cols must be >= 1, got {self.rows}x{self.cols}")
        for key in ("pitch", "elastomer_thickness", "spread_sigma"):
            if getattr(self, key) <= 0:
                raise ValueError(f"PadGeometry {key} must be > 0, got {getattr(self, key)}")
        if self.subsamples < 1:
            raise ValueError(f"PadGeometry subsamples must be >= 1, got {self.subsamples}")
        if self.size is not None and min(self.size) <= 0:
            raise ValueError(f"PadGeometry size must be positive, got {self.size}")

    @property
    def face_size(self) -> tuple[float, float]:
        return self.size or (self.rows * self.pitch, self.cols * self.pitch)

    def taxel_xy(self) -> np.ndarray:
        """(rows, cols, 2) taxel centres in the pad frame (CONTRACTS.md layout)."""
        x = (np.arange(self.rows) - (self.rows - 1) / 2) * self.pitch
        y = (np.arange(self.cols) - (self.cols - 1) / 2) * self.pitch
        return np.stack(np.meshgrid(x, y, indexing="ij"), -1)

    def sample_xy(self) -> np.ndarray:
        """(M, 2) points of the contact face where the indentation is evaluated."""
        sx, sy = self.face_size
        step = self.pitch / self.subsamples
        nx = max(1, int(round(sx / step)))
        ny = max(1, int(round(sy / step)))
        x = (np.arange(nx) - (nx - 1) / 2) * (sx / nx)
        y = (np.arange(ny) - (ny - 1) / 2) * (sy / ny)
        return np.stack(np.meshgrid(x, y, indexing="ij"), -1).reshape(-1, 2)


@dataclass(frozen=True)
class TaxelCalibration:
    """A per-taxel linear map between deformation (m) and phototransistor volts."""

    v_rest: np.ndarray  # (rows, cols) volts at zero deformation
    gain_v_per_m: np.ndarray  # (rows, cols) volts lost per metre of compression

    @property
    def scale_m_per_v(self) -> np.ndarray:
        """Metres of deformation per volt of (bias-free) signal drop."""
        return 1.0 / self.gain_v_per_m

    def volts(self, deformation_m: np.ndarray) -> np.ndarray:
        return self.v_rest - self.gain_v_per_m * deformation_m

    def deformation(self, bias_free_volts: np.ndarray) -> np.ndarray:
        """Deformation (m) from ``raw - bias`` volts (negative when pressed)."""
        return -np.asarray(bias_free_volts) * self.scale_m_per_v

    def to_dict(self) -> dict:
        return {
            "v_rest": self.v_rest.tolist(),
            "gain_v_per_m": self.gain_v_per_m.tolist(),
            "scale_m_per_v": self.scale_m_per_v.tolist(),
        }


@dataclass(frozen=True)
class VoltageModel:
    """What the SUNTouch's ADC reports for a deformation map, and what the app is told."""

    true: TaxelCalibration
    nominal: TaxelCalibration
    noise_v: float = 0.002

    @classmethod
    def sample(
        cls,
        rows: int = 6,
        cols: int = 2,
        seed: int = 0,
        v_rest_range: tuple[float, float] = (2.0, 2.5),
        gain_v_per_m: float = 500.0,
        gain_spread: float = 0.03,
        nominal_error: float = 0.01,
        noise_v: float = 0.002,
    ) -> VoltageModel:
        """Draw a pad's true calibration and a nominal one with ``nominal_error`` relative error."""
        rng = np.random.default_rng([seed, 23])
        v_rest = rng.uniform(*v_rest_range, size=(rows, cols))
        gain = gain_v_per_m * (1.0 + gain_spread * rng.standard_normal((rows, cols)))
        told = gain * (1.0 + nominal_error * rng.standard_normal((rows, cols)))
        return cls(TaxelCalibration(v_rest, gain), TaxelCalibration(v_rest.copy(), told), noise_v)

    def told_calibration(self) -> dict:
        """The nominal calibration as the configuration's ``calibration.tactile`` mapping:
        ``d = gain_m_per_V * (bias - volts) + offset_m`` per taxel, row-major."""
        return {"gain_m_per_V": self.nominal.scale_m_per_v.ravel().tolist(), "offset_m": 0.0}

    def volts(
        self, deformation_m: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Noisy, 12-bit-quantised volts (0-3.3 V) the sensor sends for a deformation map."""
        v = self.true.volts(np.asarray(deformation_m, dtype=float))
        if rng is not None and self.noise_v > 0:
            v = v + self.noise_v * rng.standard_normal(v.shape)
        levels = 2**ADC_BITS
        # np.clip(x, 0, levels - 1) to the bit (signed zeros and NaN too), without its overhead
        counts = np.minimum(np.maximum(0.0, np.rint(v / ADC_V_REF * levels)), levels - 1.0)
        return counts * (ADC_V_REF / levels)


@dataclass
class _Box:
    box_T_world: np.ndarray
    half: np.ndarray
    center: np.ndarray
    reach: float  # half-diagonal


@dataclass
class ContactModel:
    """Per-taxel deformation of the pad against the world's touchable surfaces."""

    world: World
    pad: PadGeometry = field(default_factory=PadGeometry)
    voltage: VoltageModel | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.voltage is None:
            self.voltage = VoltageModel.sample(self.pad.rows, self.pad.cols, self.seed)
        xy = self.pad.sample_xy()
        self._samples = xy
        taxels = self.pad.taxel_xy().reshape(-1, 2)
        d2 = ((taxels[:, None, :] - xy[None, :, :]) ** 2).sum(-1)
        w = np.exp(-d2 / (2 * self.pad.spread_sigma**2))
        self._weights = w / w.sum(axis=1, keepdims=True)
        self._half_diag = 0.5 * float(np.hypot(*self.pad.face_size))
        self._sample_reach = float(np.max(np.hypot(xy[:, 0], xy[:, 1])))
        # the last pose deformation() saw and its map
        self._last: tuple[bytes | None, np.ndarray] = (None, np.zeros(0))
        self._face_half = np.asarray(self.pad.face_size) / 2
        centers, radii = self.world.touchable_spheres()
        self._centers, self._radii = centers, radii
        self._r2 = radii**2
        self._tree = cKDTree(centers)
        self._query_radius = self._half_diag + float(radii.max()) + 0.02
        plane_T = self.world.world_T_plane
        self._plane_n = plane_T[:3, 2].copy()
        self._plane_p = plane_T[:3, 3].copy()
        self._plane_R = plane_T[:3, :3].copy()
        self._plane_half = self.world.plane_size / 2
        # the highest point of any touchable sphere above the plane (its top face)
        self._top_above_plane = float(np.max((centers - self._plane_p) @ self._plane_n + radii))
        self._plane_n_list = self._plane_n.tolist()
        self._plane_p_list = self._plane_p.tolist()
        self._boxes = [
            _Box(
                np.linalg.inv(o.world_T_box),
                o.size / 2,
                o.world_T_box[:3, 3].copy(),
                0.5 * float(np.linalg.norm(o.size)),
            )
            for o in self.world.occluders
            if not o.see_through
        ]

    def deformation(self, world_T_pad: np.ndarray) -> np.ndarray:
        """(rows, cols) compression in metres at the pad pose ``world_T_pad``.

        Two shortcuts give the very numbers of the full computation at a fraction
        of its cost: the map of the last pose is kept (a pad at rest is sampled
        at 1 kHz), and a pad whose face provably lies in front of every surface
        near it (``_clear_of_plane``, ``_high_above_spheres``, ``_clear_of_spheres``)
        reads exactly zero.
        """
        T = np.asarray(world_T_pad, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"world_T_pad must be 4 x 4, got shape {T.shape}")
        key = T.tobytes()
        last_key, last_map = self._last  # one read: the emulator's thread samples too
        if key == last_key:
            return last_map.copy()
        R, t = T[:3, :3], T[:3, 3]
        boxes = [
            box
            for box in self._boxes
            if np.linalg.norm(box.center - t) < box.reach + self._half_diag + 0.01
        ]
        clear = False
        if not boxes:
            rows = T.tolist()  # plain floats: the proofs are a few products of 3-vectors
            x, y, z, o = ([rows[i][j] for i in range(3)] for j in range(4))
            clear = self._clear_of_plane(x, y, z, o)
        if clear and self._high_above_spheres(z, o):
            out = np.zeros((self.pad.rows, self.pad.cols))  # no neighbour search needed
        else:
            idx = self._tree.query_ball_point(t, self._query_radius)
            if clear and self._clear_of_spheres(R, t, idx):
                out = np.zeros((self.pad.rows, self.pad.cols))
            else:
                a = R[:, 2]
                points = t + self._samples @ R[:, :2].T  # (M, 3) world
                height = self._plane_height(points, a)
                if idx:
                    height = np.maximum(height, self._sphere_height(np.asarray(idx), R, t))
                for box in boxes:
                    height = np.maximum(height, self._box_height(box, points, a))
                indentation = np.minimum(np.maximum(0.0, height), self.pad.elastomer_thickness)
                out = (self._weights @ indentation).reshape(self.pad.rows, self.pad.cols)
        self._last = (key, out)
        return out.copy()

    # --- proofs that the map is zero (upper bounds of the heights computed below) -------
    # Each bound holding below -1 nm (far beyond rounding) means every height the full
    # computation would find is negative, so the clipped indentation and the map are
    # exactly zero; a bound that does not hold only means the full computation runs.
    def _clear_of_plane(
        self, x: list[float], y: list[float], a: list[float], t: list[float]
    ) -> bool:
        """No face sample reaches the plane (pad axes ``x, y, a``, origin ``t``): a sample
        ``t + x u + y v`` sees it at ``((p - t)·n - u x·n - v y·n) / (n·a)
        <= ((p - t)·n + |(u, v)|max |(x·n, y·n)|) / (n·a)`` (:meth:`_plane_height`; a pad
        not facing the plane sees none of it)."""
        n, p = self._plane_n_list, self._plane_p_list
        n_dot_a = n[0] * a[0] + n[1] * a[1] + n[2] * a[2]
        if n_dot_a < 1e-3:
            return True
        xn = n[0] * x[0] + n[1] * x[1] + n[2] * x[2]
        yn = n[0] * y[0] + n[1] * y[1] + n[2] * y[2]
        p_t = (p[0] - t[0]) * n[0] + (p[1] - t[1]) * n[1] + (p[2] - t[2]) * n[2]
        return (p_t + self._sample_reach * math.hypot(xn, yn)) / n_dot_a <= -_CLEAR_M

    def _high_above_spheres(self, a: list[float], t: list[float]) -> bool:
        """No sphere the neighbour search could return reaches the face, without the search.

        A sphere at ``c`` (radius ``r``) found within ``ρ`` of ``t`` sees the face at
        most at ``(c - t)·a + r <= (c - p)·n + r - (t - p)·n + ρ |a - n|`` (``a = n + (a - n)``),
        and ``(c - p)·n + r`` is at most the highest sphere top above the plane.
        """
        n, p = self._plane_n_list, self._plane_p_list
        above = (t[0] - p[0]) * n[0] + (t[1] - p[1]) * n[1] + (t[2] - p[2]) * n[2]
        tilt = self._query_radius * math.hypot(a[0] - n[0], a[1] - n[1], a[2] - n[2])
        return self._top_above_plane - above + tilt <= -_CLEAR_M

    def _clear_of_spheres(self, R: np.ndarray, t: np.ndarray, idx: list[int]) -> bool:
        """No sphere of ``idx`` reaches the face: in the pad frame a sphere sees it at
        ``z + sqrt(r² - dx² - dy²) <= z + r`` (:meth:`_sphere_height`)."""
        if not idx:
            return True
        ii = np.asarray(idx)
        z = (self._centers[ii] - t) @ R[:, 2]
        return float(np.max(z + self._radii[ii])) <= -_CLEAR_M

    def volts(
        self, deformation_m: np.ndarray, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """The SUNTouch's raw volts for a deformation map (see :class:`VoltageModel`)."""
        voltage = self.voltage
        assert voltage is not None  # set in __post_init__
        return voltage.volts(deformation_m, rng)

    # --- closed-form surface heights along the pad's z, relative to its face -----------
    def _plane_height(self, points: np.ndarray, a: np.ndarray) -> np.ndarray:
        n_dot_a = float(self._plane_n @ a)
        if n_dot_a < 1e-3:  # pad not facing the plane's top side
            return np.full(len(points), -np.inf)
        s = (self._plane_p - points) @ self._plane_n / n_dot_a
        hit = points + s[:, None] * a
        uv = (hit - self._plane_p) @ self._plane_R[:, :2]
        inside = np.all(np.abs(uv) <= self._plane_half, axis=1)
        return np.where(inside, s, -np.inf)

    def _sphere_height(self, idx: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        local = (self._centers[idx] - t) @ R  # (k, 3) in the pad frame
        r = self._radii[idx]
        # only spheres over the face and not wholly below it can indent it
        keep = (
            (np.abs(local[:, 0]) < self._face_half[0] + r)
            & (np.abs(local[:, 1]) < self._face_half[1] + r)
            & (local[:, 2] > -r)
        )
        if not keep.any():
            return np.full(len(self._samples), -np.inf)
        local, idx = local[keep], idx[keep]
        dx = local[None, :, 0] - self._samples[:, 0:1]
        dy = local[None, :, 1] - self._samples[:, 1:2]
        rest = self._r2[idx][None, :] - dx * dx - dy * dy  # (M, k)
        s = np.where(rest > 0, local[None, :, 2] + np.sqrt(np.maximum(rest, 0.0)), -np.inf)
        return s.max(axis=1)

    def _box_height(self, box: _Box, points: np.ndarray, a: np.ndarray) -> np.ndarray:
        p = points @ box.box_T_world[:3, :3].T + box.box_T_world[:3, 3]
        d = box.box_T_world[:3, :3] @ a
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
            t1 = (-box.half - p) * inv
            t2 = (box.half - p) * inv
        t_in = np.minimum(t1, t2).max(axis=1)
        t_out = np.maximum(t1, t2).min(axis=1)
        return np.where(t_out >= t_in, t_out, -np.inf)
