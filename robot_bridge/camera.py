"""A pinhole camera in the sagittal plane: a one-column image and a red-blob detector.

The camera sits on the robot's head and looks along the head's axis. In the side view its
image is one vertical column of ``height_px`` pixels spanning ``vfov_deg``; row 0 is the
top. A ray at angle ``psi`` above the optical axis lands on row
``v = cy - f * tan(psi)`` with ``cy = height_px / 2`` and ``f = cy / tan(vfov / 2)``.

Rendering is analytic: each row is coloured by the fraction of it covered by the ball
(red), the rest by the background (achromatic ground below the horizon, achromatic sky
above). Because the background is grey, the red chroma ``R - (G + B) / 2`` of a row equals
the ball's coverage of that row, and the detector recovers the ball's edges to sub-pixel
precision. The limbs are off the camera's midline plane (shoulders 82 mm, hips 37 mm to the
side) and are not drawn: only the ground and the ball are.

The elevation of the ball is the head pitch plus the angle of the blob's centre row. The
centre row is the row whose ray bisects the two edge rays; for a sphere that is exactly
the ray to its centre (the two tangent rays are symmetric about it), so the measured angle
has no perspective bias.

With ``CameraParams.quantise`` the detector sees the pixel grid instead: the ball is
rasterised on the full ``width_px`` x ``height_px`` image (a pixel is lit when the ray
through its centre meets the ball; the ball lies on the camera's midline plane, so its image
is centred on the principal point, column ``width_px / 2``), and the detection's centre row
and size are those of the lit pixels: the centre is their centroid (sub-pixel from the
blob's shape, as a blob detector gives; the area centroid, so with the small perspective
bias of an off-axis sphere's image), the size the number of rows they span (an integer).
The centroid noise is added after. The image column `render` returns is then the lit
pixels of the column at the principal point.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from cx_bodysize.validation import Validated, check_number, param
from robot_bridge.default_body import default_figures

__all__ = ["CameraParams", "Detection", "PinholeCamera"]

_SKY = 0.85  # grey level of the sky, achromatic
_GROUND = 0.45  # grey level of the ground, achromatic
_RED = np.array([0.9, 0.05, 0.05])  # the ball's colour; chroma R - (G + B)/2 = 0.85


#: The default body's camera (``darwin_op2.toml``'s ``[camera]``): the class defaults.
_DEFAULT = default_figures(
    "camera", ("width_px", "height_px", "hfov_deg", "vfov_deg", "min_chroma")
)


@dataclass(frozen=True)
class CameraParams(Validated):
    """Optics of a head camera; the defaults are the default body's (Darwin-OP2's).

    Each field's default is read from ``robot_bridge/bodies/darwin_op2.toml`` (its
    ``[camera]``), the one place the figures quoted below are written.

    Parameters
    ----------
    width_px : int, px, > 0
        Horizontal resolution (320), kept for the top view; the side view uses one column.
    height_px : int, px, > 1
        Vertical resolution (240).
    hfov_deg : float, deg, in (0, 180)
        Horizontal field of view (58).
    vfov_deg : float, deg, in (0, 180)
        Vertical field of view (46).
    min_chroma : float, in (0, 1)
        A row belongs to the blob if its red coverage exceeds this fraction.
    quantise : bool
        False (the default): the ideal detector, the ball's edges to sub-pixel precision
        from each row's coverage. True: the pixel grid, a pixel lit or not (its centre ray
        meets the ball or not); centre row and size (px) are those of the lit pixels of the
        whole image (see the module docstring).
    """

    width_px: int = param(_DEFAULT["width_px"], ge=1)  # px
    height_px: int = param(_DEFAULT["height_px"], ge=2)  # px
    hfov_deg: float = param(_DEFAULT["hfov_deg"], gt=0, lt=180)  # deg
    vfov_deg: float = param(_DEFAULT["vfov_deg"], gt=0, lt=180)  # deg
    min_chroma: float = param(_DEFAULT["min_chroma"], gt=0, lt=1)
    quantise: bool = False

    @property
    def focal_x_px(self) -> float:
        """Horizontal focal length, px."""
        return (self.width_px / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def focal_px(self) -> float:
        """Vertical focal length, px."""
        return (self.height_px / 2) / math.tan(math.radians(self.vfov_deg) / 2)


@functools.cache
def _compiled_lit_rows():
    """``cx_lit_rows`` of the robot's compiled stepper library (`robot_bridge.stepper`), or
    None where it is not had (no compiler, ``CX_BODYSIZE_FAST_STEP=0``): then numpy computes
    the same counts."""
    from robot_bridge import stepper

    if not stepper.fast_step_enabled():
        return None
    built = stepper.library()
    return None if built is None else built[0].cx_lit_rows


class Detection(NamedTuple):
    """What the red-blob detector found in one image.

    Attributes
    ----------
    visible : bool
        False if there is no red blob (the fields below are then NaN).
    centroid_px : float, px
        Sub-pixel row of the blob's centre (0 = top edge of the image), noise included.
    size_px : float, px
        Apparent size: the blob's vertical extent (sum of row coverages).
    elevation_rad : float, rad
        Angle of the ray to the ball's centre above horizontal: head pitch + pixel angle.
    clipped : bool
        True if the blob touches the image border (the centre is then unreliable).
    """

    visible: bool
    centroid_px: float
    size_px: float
    elevation_rad: float
    clipped: bool

    @classmethod
    def not_visible(cls) -> Detection:
        """The result for an image without a ball."""
        nan = float("nan")
        return cls(False, nan, nan, nan, False)


class PinholeCamera:
    """Renders the sagittal scene into a pixel column and detects the red ball in it.

    Parameters
    ----------
    params : CameraParams, optional
    centroid_noise_px : float, px, >= 0
        Standard deviation of Gaussian noise added to the detected centre row.
    rng : numpy.random.Generator or int or None
        Source of the noise (or its seed). Required for reproducible noise.
    """

    def __init__(
        self,
        params: CameraParams | None = None,
        centroid_noise_px: float = 0.0,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        self.params = params if params is not None else CameraParams()
        self.centroid_noise_px = check_number(
            "PinholeCamera", "centroid_noise_px", centroid_noise_px, ge=0
        )
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        h = self.params.height_px
        self._cy = h / 2
        self._f = self.params.focal_px
        # Row boundaries 0..h and the ray angles through them (above the axis, rad).
        self._edges_px = np.arange(h + 1, dtype=float)
        self._row_centres = np.arange(h, dtype=float) + 0.5

    # --- projection ----------------------------------------------------------------------
    def angle_to_row(self, psi_rad: float | np.ndarray) -> float | np.ndarray:
        """Image row (px, sub-pixel) of a ray ``psi_rad`` above the optical axis."""
        return self._cy - self._f * np.tan(psi_rad)

    def row_to_angle(self, row_px: float | np.ndarray) -> float | np.ndarray:
        """Angle above the optical axis (rad) of the ray through image row ``row_px``."""
        return np.arctan((self._cy - np.asarray(row_px, dtype=float)) / self._f)

    # --- rendering -------------------------------------------------------------------------
    def render(
        self,
        camera_xy: np.ndarray,
        pitch_rad: float,
        ball_xy: np.ndarray | None,
        ball_radius_m: float,
    ) -> np.ndarray:
        """Render the image column seen from ``camera_xy`` looking at ``pitch_rad``.

        Parameters
        ----------
        camera_xy : array, shape (2,), m
            Camera position.
        pitch_rad : float, rad
            Optical axis above horizontal.
        ball_xy : array, shape (2,), m, or None
            Ball centre, or None for no ball.
        ball_radius_m : float, m

        Returns
        -------
        ndarray, shape (height_px, 3), float in [0, 1]
            RGB of each row, row 0 at the top.
        """
        cam = np.asarray(camera_xy, dtype=float)
        psi = self.row_to_angle(self._row_centres)
        elev = pitch_rad + psi
        grey = np.where((elev < 0) & (cam[1] > 0), _GROUND, _SKY)
        img = np.repeat(grey[:, None], 3, axis=1)
        if ball_xy is None:
            return img
        ball = np.asarray(ball_xy, dtype=float)
        if self.params.quantise:
            lit = self._lit_columns(cam, pitch_rad, ball, ball_radius_m)
            cover = (lit[1] > 0).astype(float)  # the column at the principal point
        else:
            cover = self._ball_coverage(cam, pitch_rad, ball, ball_radius_m)
        return img * (1.0 - cover[:, None]) + _RED[None, :] * cover[:, None]

    def _ball_coverage(
        self, cam: np.ndarray, pitch: float, ball: np.ndarray, radius: float
    ) -> np.ndarray:
        h = self.params.height_px
        rel = ball - cam
        dist = float(np.hypot(*rel))
        if dist <= radius:
            return np.ones(h)  # the camera is inside the ball: all red
        centre = math.atan2(rel[1], rel[0]) - pitch
        centre = (centre + math.pi) % (2 * math.pi) - math.pi
        half = math.asin(radius / dist)
        lo, hi = centre - half, centre + half  # angles above the axis
        limit = math.pi / 2 - 1e-9
        if hi <= -limit or lo >= limit or abs(centre) >= math.pi / 2:
            return np.zeros(h)  # behind the camera
        top = float(self.angle_to_row(min(hi, limit)))  # smaller row number
        bottom = float(self.angle_to_row(max(lo, -limit)))
        edges = self._edges_px
        return np.clip(np.minimum(edges[1:], bottom) - np.maximum(edges[:-1], top), 0.0, 1.0)

    def _lit_columns(
        self, cam: np.ndarray, pitch: float, ball: np.ndarray, radius: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rasterised ball: per row, how many pixels of the whole image are lit (a
        pixel is lit when the ray through its centre meets the ball), and whether the
        column at the principal point (``width_px // 2``) is lit there (0 or 1)."""
        p = self.params
        h, w = p.height_px, p.width_px
        rel = ball - cam
        dist = float(np.hypot(*rel))
        if dist <= radius:
            return np.full(h, w), np.ones(h)  # the camera is inside the ball: all red
        centre = math.atan2(rel[1], rel[0]) - pitch
        cos_half = math.sqrt(1.0 - (radius / dist) ** 2)
        compiled = _compiled_lit_rows()
        if compiled is not None:  # the same operations in C, a look's numpy overhead saved
            count, on_axis = np.empty(h), np.empty(h)
            compiled(
                h, w, self._cy, self._f, p.focal_x_px, math.sin(centre), math.cos(centre),
                cos_half, count.ctypes.data, on_axis.ctypes.data,
            )  # fmt: skip
            return count, on_axis
        # The ray through a pixel centre, (x, y, 1) in units of the focal lengths (x to
        # the side, y up), meets the ball iff its angle to the ball's direction
        # (0, sin c, cos c) is at most asin(radius / dist):
        # y sin c + cos c >= cos_half * sqrt(x^2 + y^2 + 1).
        y = (self._cy - self._row_centres) / self._f
        a = y * math.sin(centre) + math.cos(centre)
        x2 = np.where(a > 0, (a / cos_half) ** 2 - 1.0 - y**2, -1.0)
        half_px = np.sqrt(np.clip(x2, 0.0, None)) * p.focal_x_px  # half-chord, px
        half_px = np.where(x2 >= 0, half_px, -1.0)
        # Columns j (centres j + 0.5) with |j + 0.5 - w/2| <= half_px, inside the image.
        cx = w / 2
        first = np.clip(np.ceil(cx - 0.5 - half_px), 0, w)
        last = np.clip(np.floor(cx - 0.5 + half_px), -1, w - 1)
        count = np.where(half_px >= 0, np.clip(last - first + 1, 0, None), 0)
        mid = w // 2
        on_axis = ((first <= mid) & (mid <= last) & (count > 0)).astype(float)
        return count, on_axis

    def _detect_quantised(
        self, cam: np.ndarray, pitch: float, ball: np.ndarray | None, radius: float
    ) -> Detection:
        """The detection of the lit pixels (``CameraParams.quantise``)."""
        if ball is None:
            return Detection.not_visible()
        count = self._lit_columns(cam, pitch, np.asarray(ball, dtype=float), radius)[0]
        rows = np.flatnonzero(count > 0)
        if rows.size == 0:
            return Detection.not_visible()
        # The ball's image is convex: its lit rows are one run.
        a, b = int(rows[0]), int(rows[-1])
        n = count[a : b + 1]
        centre = float(np.dot(n, self._row_centres[a : b + 1]) / n.sum())
        size = float(b - a + 1)
        clipped = a == 0 or b == self.params.height_px - 1
        return self._detection(centre, size, pitch, bool(clipped))

    def _detection(self, centre: float, size: float, pitch: float, clipped: bool) -> Detection:
        """The detection of a blob centred on row ``centre`` (px), noise added."""
        if self.centroid_noise_px > 0:
            centre += float(self.rng.normal(0.0, self.centroid_noise_px))
        elevation = pitch + float(self.row_to_angle(centre))
        return Detection(True, centre, size, elevation, clipped)

    # --- detection -------------------------------------------------------------------------
    def detect(self, image: np.ndarray, pitch_rad: float) -> Detection:
        """Find the red blob in an image column.

        Parameters
        ----------
        image : ndarray, shape (height_px, 3)
            RGB from `render`.
        pitch_rad : float, rad
            Head pitch when the image was taken (proprioception).

        Returns
        -------
        Detection
            ``Detection.not_visible()`` if there is no blob.
        """
        img = np.asarray(image, dtype=float)
        chroma = (img[:, 0] - 0.5 * (img[:, 1] + img[:, 2])) / (_RED[0] - 0.5 * (_RED[1] + _RED[2]))
        cover = np.clip(chroma, 0.0, 1.0)
        rows = np.flatnonzero(cover > self.params.min_chroma)
        if rows.size == 0:
            return Detection.not_visible()
        # The largest contiguous run is the ball.
        breaks = np.flatnonzero(np.diff(rows) > 1)
        starts = np.r_[rows[0], rows[breaks + 1]]
        ends = np.r_[rows[breaks], rows[-1]]
        k = int(np.argmax(ends - starts))
        a, b = int(starts[k]), int(ends[k])
        size = float(cover[a : b + 1].sum())
        if a == b:
            top = a + 0.5 - 0.5 * cover[a]
            bottom = a + 0.5 + 0.5 * cover[a]
        else:
            top = a + 1.0 - cover[a]
            bottom = b + cover[b]
        clipped = a == 0 or b == self.params.height_px - 1
        psi = 0.5 * (float(self.row_to_angle(top)) + float(self.row_to_angle(bottom)))
        centre = float(self.angle_to_row(psi))
        return self._detection(centre, size, pitch_rad, bool(clipped))

    def look(
        self,
        camera_xy: np.ndarray,
        pitch_rad: float,
        ball_xy: np.ndarray | None,
        ball_radius_m: float,
    ) -> Detection:
        """Render and detect in one call; see `render` and `detect`.

        ``camera_xy`` and ``ball_xy`` are in m, ``pitch_rad`` in rad, ``ball_radius_m`` in m.
        With ``CameraParams.quantise`` the detection is of the lit pixels of the whole
        image, not of the column `render` returns.
        """
        if self.params.quantise:
            cam = np.asarray(camera_xy, dtype=float)
            return self._detect_quantised(cam, pitch_rad, ball_xy, ball_radius_m)
        return self.detect(self.render(camera_xy, pitch_rad, ball_xy, ball_radius_m), pitch_rad)
