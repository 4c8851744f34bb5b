"""Tracks: a line drawn on the floor.

A track is a closed centreline (the line the robot follows, in driving direction) plus the floor
texture the camera sees: road grey 74, line black 0, and 178 beyond the road (what the original
Gazebo camera saw where its ray hit nothing). World frame in metres, yaw counter-clockwise from +x.

Built in:

* ``race_city``: the original world's outer line, driven counter-clockwise (about 49.1 m).
* ``race_city_inner``: the inner line of the same world, counter-clockwise (about 46.1 m).
* ``random:SEED``: a seeded random closed track (smooth, star-shaped, radius of curvature >= 1 m).
* ``PATH.png`` with a scale in metres per pixel: a drawing whose dark pixels are the line.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from linefollow.common.cache import cached_array, key_of
from linefollow.common.errors import LinefollowError, not_a

ROAD_GREY = 74
LINE_BLACK = 0
BEYOND_ROAD = 178
_SOURCE = FsPath(__file__).read_bytes()   # what paints a floor: a cached floor's key


class TrackError(LinefollowError):
    """A track name, file or drawing that cannot be used."""


# ---------------------------------------------------------------------------------------------
# Centrelines


class Centreline:
    """A closed polyline, densely sampled, with arc length and projection of poses onto it."""

    def __init__(self, points: np.ndarray):
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise TrackError("a centreline needs at least 3 points of (x, y)")
        if np.hypot(*(pts[0] - pts[-1])) < 1e-9:
            pts = pts[:-1]  # closed implicitly: the last segment runs back to the first point
        self.points = pts
        self.seg_vec = np.roll(pts, -1, axis=0) - pts
        self.seg_len = np.hypot(self.seg_vec[:, 0], self.seg_vec[:, 1])
        if np.any(self.seg_len <= 0):
            raise TrackError("a centreline has repeated points")
        self.seg_dir = self.seg_vec / self.seg_len[:, None]
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)[:-1]])  # arc length at each vertex
        self.length = float(self.seg_len.sum())
        self.spacing = float(self.seg_len.max())

    def __len__(self) -> int:
        return len(self.points)

    def offset(self, d: float) -> "Centreline":
        """The curve shifted by ``d`` metres to its left (vertex normals of a dense polyline)."""
        t_prev = np.roll(self.seg_dir, 1, axis=0)
        tangent = t_prev + self.seg_dir
        tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
        return Centreline(self.points + d * normal)

    def point_at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Position and heading at arc length ``s`` (wrapped onto the loop)."""
        s = np.mod(np.asarray(s, dtype=np.float64), self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self) - 1)
        xy = self.points[i] + (s - self.s[i])[..., None] * self.seg_dir[i]
        yaw = np.arctan2(self.seg_dir[i, 1], self.seg_dir[i, 0])
        return xy, yaw

    def project(self, xy: np.ndarray, hint: np.ndarray | None = None,
                max_walk: int | None = None):
        """Nearest point on the line of each position in ``xy`` (..., 2).

        Returns (s, signed cross-track distance, left positive, segment index). Without ``hint``
        every segment is searched. With ``hint`` (the previous segment index of each position)
        the search walks from the hint to the neighbouring segment, forward first, while that is
        strictly closer (at most ``max_walk`` steps, default the whole loop): the nearest point
        near the hint, which is the nearest overall for a robot that moved a few centimetres
        along a line whose radius of curvature exceeds its distance to it. This costs a few
        segment evaluations instead of thousands; ``_kernels._project`` walks the same way with
        the same arithmetic.
        """
        xy = np.asarray(xy, dtype=np.float64)
        flat = xy.reshape(-1, 2)
        shape = xy.shape[:-1]
        if hint is None:
            s, dist, seg = self._project_all(flat)
            return s.reshape(shape), dist.reshape(shape), seg.reshape(shape)
        m = len(self)
        px, py = flat[:, 0], flat[:, 1]
        j = np.asarray(hint, dtype=np.int64).reshape(-1) % m
        d, t = self._seg_d2(j, px, py)
        jn = (j + 1) % m
        dn, tn = self._seg_d2(jn, px, py)
        jp = (j - 1) % m
        dp, tp = self._seg_d2(jp, px, py)
        fwd = dn < d
        back = ~fwd & (dp < d)
        step = np.where(fwd, 1, np.where(back, -1, 0))
        j = np.where(fwd, jn, np.where(back, jp, j))
        d = np.where(fwd, dn, np.where(back, dp, d))
        t = np.where(fwd, tn, np.where(back, tp, t))
        active = np.flatnonzero(step)
        for _ in range(m if max_walk is None else max_walk):
            if not len(active):
                break
            jc = (j[active] + step[active]) % m
            dc, tc = self._seg_d2(jc, px[active], py[active])
            better = dc < d[active]
            active = active[better]
            j[active], d[active], t[active] = jc[better], dc[better], tc[better]
        rx = px - self.points[j, 0]
        ry = py - self.points[j, 1]
        s = self.s[j] + t
        cross = self.seg_dir[j, 0] * ry - self.seg_dir[j, 1] * rx
        dist = np.sqrt(d) * np.where(cross >= 0, 1.0, -1.0)
        return s.reshape(shape), dist.reshape(shape), j.reshape(shape)

    def _seg_d2(self, j: np.ndarray, x: np.ndarray, y: np.ndarray):
        """Squared distance of (x, y) to segments j and the clamped position t along them.

        Written out (not einsum or clip) so that the compiled kernel repeats it bit for bit.
        """
        p0x, p0y = self.points[j, 0], self.points[j, 1]
        dx, dy = self.seg_dir[j, 0], self.seg_dir[j, 1]
        t = (x - p0x) * dx + (y - p0y) * dy
        t = np.minimum(np.maximum(t, 0.0), self.seg_len[j])
        ex = x - (p0x + t * dx)
        ey = y - (p0y + t * dy)
        return ex * ex + ey * ey, t

    def _project_all(self, flat: np.ndarray, chunk: int = 64):
        """Search of every segment (first of equally near ones), in chunks of positions."""
        out_s, out_d, out_seg = np.empty(len(flat)), np.empty(len(flat)), np.empty(len(flat), np.int64)
        p0, d = self.points, self.seg_dir
        for a in range(0, len(flat), chunk):
            f = flat[a:a + chunk]
            rx = f[:, None, 0] - p0[None, :, 0]
            ry = f[:, None, 1] - p0[None, :, 1]
            t = np.minimum(np.maximum(rx * d[:, 0] + ry * d[:, 1], 0.0), self.seg_len)
            ex = f[:, None, 0] - (p0[:, 0] + t * d[:, 0])
            ey = f[:, None, 1] - (p0[:, 1] + t * d[:, 1])
            dist2 = ex * ex + ey * ey
            seg = np.argmin(dist2, axis=1)
            rows = np.arange(len(f))
            cross = d[seg, 0] * ry[rows, seg] - d[seg, 1] * rx[rows, seg]
            out_s[a:a + chunk] = self.s[seg] + t[rows, seg]
            out_d[a:a + chunk] = np.sqrt(dist2[rows, seg]) * np.where(cross >= 0, 1.0, -1.0)
            out_seg[a:a + chunk] = seg
        return out_s, out_d, out_seg


def chain_segments(start: tuple[float, float], heading: float, segments, spacing: float = 0.01):
    """Points of a path of tangent straights ``("S", length)`` and arcs ``("A", radius, angle)``.

    A positive arc angle turns left (counter-clockwise). Returns (points, end point, end heading).
    """
    x, y = start
    th = heading
    out = [np.array([[x, y]])]
    for seg in segments:
        if seg[0] == "S":
            n = max(1, int(math.ceil(seg[1] / spacing)))
            u = np.linspace(0, seg[1], n + 1)[1:]
            pts = np.stack([x + u * math.cos(th), y + u * math.sin(th)], axis=1)
            x, y = pts[-1]
        else:
            _, radius, angle = seg
            n = max(1, int(math.ceil(abs(angle) * radius / spacing)))
            side = 1.0 if angle > 0 else -1.0
            cx, cy = x - side * radius * math.sin(th), y + side * radius * math.cos(th)
            a0 = th - side * math.pi / 2
            a = a0 + np.linspace(0, angle, n + 1)[1:]
            pts = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a)], axis=1)
            x, y = pts[-1]
            th += angle
        out.append(pts)
    return np.concatenate(out), (x, y), th


# ---------------------------------------------------------------------------------------------
# Floor texture


@dataclass(frozen=True)
class Floor:
    """A top-down grey texture: ``image[row, col]`` covers x in [x_min + col t, x_min + (col+1) t],
    y in [y_max - (row+1) t, y_max - row t]; north (+y) is up, as in a map."""

    image: np.ndarray
    x_min: float
    y_max: float
    texel: float

    @property
    def extent(self) -> tuple[float, float, float, float]:
        h, w = self.image.shape
        return (self.x_min, self.x_min + w * self.texel, self.y_max - h * self.texel, self.y_max)

    def sample(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Nearest-texel grey values at world positions; 178 outside the texture."""
        return self.texels(np.floor((self.y_max - y) / self.texel),
                           np.floor((x - self.x_min) / self.texel))

    def texels(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Grey values of texels at whole-number float (row, col); 178 outside the texture
        (NaN and far-off positions included: the bounds are tested in float)."""
        h, w = self.image.shape
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        flat = np.where(inside, row * w + col, 0).astype(np.int64)
        return np.where(inside, self.image.ravel()[flat], BEYOND_ROAD).astype(np.uint8)


def _stamp_band(image, floor_geom, line: Centreline, half_width: float, value: int) -> None:
    """Paint every texel whose centre lies within ``half_width`` of the polyline."""
    x_min, y_max, texel = floor_geom
    h, w = image.shape
    # Resample coarsely for wide bands: each stamp costs (band / texel)^2 texel tests.
    step = min(max(half_width / 4, 0.005), 0.1)
    n = max(8, int(math.ceil(line.length / step)))
    pts, _ = line.point_at(np.linspace(0, line.length, n, endpoint=False))
    nxt = np.roll(pts, -1, axis=0)
    reach = half_width + step
    k = int(math.ceil(2 * reach / texel)) + 2
    grid = np.arange(k) - k // 2
    for chunk in range(0, n, 256):
        a, b = pts[chunk:chunk + 256], nxt[chunk:chunk + 256]
        mid = (a + b) / 2
        c0 = np.floor((mid[:, 0] - x_min) / texel).astype(np.int64)
        r0 = np.floor((y_max - mid[:, 1]) / texel).astype(np.int64)
        cols = c0[:, None, None] + grid[None, None, :]
        rows = r0[:, None, None] + grid[None, :, None]
        cx = x_min + (cols + 0.5) * texel
        cy = y_max - (rows + 0.5) * texel
        d = b - a
        dd = np.maximum(np.sum(d * d, axis=1), 1e-18)[:, None, None]
        t = np.clip(((cx - a[:, 0, None, None]) * d[:, 0, None, None]
                     + (cy - a[:, 1, None, None]) * d[:, 1, None, None]) / dd, 0, 1)
        ex = cx - (a[:, 0, None, None] + t * d[:, 0, None, None])
        ey = cy - (a[:, 1, None, None] + t * d[:, 1, None, None])
        hit = (ex * ex + ey * ey <= half_width * half_width)
        rows_b, cols_b = np.broadcast_arrays(rows, cols)
        hit &= (rows_b >= 0) & (rows_b < h) & (cols_b >= 0) & (cols_b < w)
        image[rows_b[hit], cols_b[hit]] = value


def render_floor(lines, road: Centreline | None, road_width: float, texel: float = 0.005,
                 margin: float = 0.3) -> Floor:
    """Texture with the road band (grey) and the painted lines (black) on 'nothing' (178)."""
    allpts = np.concatenate([ln.points for ln, _ in lines] + ([road.points] if road else []))
    reach = max([road_width / 2] if road else [0.0]) + margin
    x_min = float(np.floor((allpts[:, 0].min() - reach) / texel) * texel)
    y_max = float(np.ceil((allpts[:, 1].max() + reach) / texel) * texel)
    w = int(math.ceil((allpts[:, 0].max() + reach - x_min) / texel))
    h = int(math.ceil((y_max - (allpts[:, 1].min() - reach)) / texel))
    geom = (x_min, y_max, texel)

    def paint() -> np.ndarray:
        if road is None:
            image = np.full((h, w), ROAD_GREY, np.uint8)
        else:
            # The road edge only matters far from the line: paint it on a 4x coarser grid.
            f = 4
            coarse = np.full((-(-h // f), -(-w // f)), BEYOND_ROAD, np.uint8)
            _stamp_band(coarse, (x_min, y_max, texel * f), road, road_width / 2, ROAD_GREY)
            image = np.repeat(np.repeat(coarse, f, axis=0), f, axis=1)[:h, :w].copy()
        for line, width in lines:
            _stamp_band(image, geom, line, width / 2, LINE_BLACK)
        return image

    # Painting race_city takes 0.4 s, which every command paid: the texture is kept in the
    # cache, keyed by what paints it (this module's source included).
    parts = [ln.points.tobytes() + np.float64(wd).tobytes() for ln, wd in lines]
    key = key_of(_SOURCE, np.array([road_width, texel, margin]).tobytes(),
                 road.points.tobytes() if road is not None else b"", *parts)
    return Floor(cached_array("floors", key, (h, w), np.uint8, paint), x_min, y_max, texel)


@dataclass(frozen=True)
class Bands:
    """A floor as bands across a ``reference`` centreline (what ``analytic`` renders): the floor
    points whose signed distance u from it (left positive) lies in [u_lo, u_hi] are ``grey``,
    in paint order (a later band covers an earlier one), ``base`` where no band holds."""

    reference: Centreline
    bands: tuple[tuple[float, float, int], ...]
    base: int = BEYOND_ROAD


# ---------------------------------------------------------------------------------------------
# Tracks


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    yaw: float
    name: str = ""


@dataclass
class Track:
    """The followed line, its floor texture and the start poses on the line."""

    name: str
    line: Centreline
    line_width: float
    floor: Floor
    start_poses: list[Pose] = field(default_factory=list)  # the first is the default start
    bands: Bands | None = None   # the floor's geometry where it is known (not for a drawing)
    # metres either side over which the limit (driving.limit) averages the line's curvature:
    # 0 where the line is exact (built-in arcs, random splines), TRACED_CURVATURE_SPAN for a
    # drawing, whose traced line zigzags by pixels (a 0.6 m ring read corners of 0.1 m)
    curvature_span: float = 0.0

    @property
    def length(self) -> float:
        return self.line.length

    def describe(self) -> str:
        return (f"{self.name}: line {self.length:.2f} m long, {self.line_width * 1000:.0f} mm wide, "
                f"{len(self.start_poses)} start pose(s), floor {self.floor.image.shape[1]}x"
                f"{self.floor.image.shape[0]} texels of {self.floor.texel * 1000:.1f} mm")


# The original world (values derived from its model and the top-down render of its texture).
RACE_CITY_LINE_WIDTH = 0.069
RACE_CITY_ROAD_WIDTH = 1.12
RACE_CITY_LINE_GAP = 0.465          # outer to inner line, centre to centre
# Outer line, counter-clockwise: straights at y = -6.2376, -2.8926, 1.7624, 5.1024 and x = -6.429;
# arc radii follow from those straights so that every segment is tangent to the next.
_RC_START = (-4.759, -6.2376)
_RC_SEGMENTS = (
    ("S", 6.001),                       # 1 bottom straight, +x
    ("A", 1.6725, math.pi),             # 2 left hairpin
    ("S", 1.000),                       # 3 straight, -x
    ("A", 2.3275, -math.pi),            # 4 the big right "C"
    ("S", 3.000),                       # 5 straight, +x
    ("A", 1.6700, math.pi),             # 6 left hairpin
    ("S", 8.001),                       # 7 top straight, -x
    ("A", 1.6700, math.pi / 2),         # 8 left corner
    ("S", 8.000),                       # 9 left straight, -y
    ("A", 1.6700, math.pi / 2),         # 10 left corner back onto the bottom straight
)
# Reset poses of the original code that lie on each line, facing the counter-clockwise direction.
RACE_CITY_POSES = (
    Pose(-0.9032014349, -6.22487658223, 0.0, "straight line (long) going into left curve"),
    Pose(-3.4032014349, -6.22487658223, 0.0, "initial starting position"),
    Pose(0.4132014349, -6.22487658223, 0.0, "straight line going into left curve"),
)
RACE_CITY_INNER_POSES = (
    Pose(-0.9032014349, -5.7726, 0.0, "straight line (long) going into left curve, inner line"),
    Pose(0.930205421421, -5.77364575559, 0.0, "sharp left curve"),
)


@functools.lru_cache(maxsize=4)
def _race_city_parts(texel: float):
    pts, end, _ = chain_segments(_RC_START, 0.0, _RC_SEGMENTS)
    outer = Centreline(pts)
    road = outer.offset(RACE_CITY_LINE_GAP / 2)
    inner = outer.offset(RACE_CITY_LINE_GAP)
    floor = render_floor([(outer, RACE_CITY_LINE_WIDTH), (inner, RACE_CITY_LINE_WIDTH)],
                         road, RACE_CITY_ROAD_WIDTH, texel)
    floor.image.setflags(write=False)
    hw, road = RACE_CITY_LINE_WIDTH / 2, RACE_CITY_ROAD_WIDTH / 2
    gap, mid = RACE_CITY_LINE_GAP, RACE_CITY_LINE_GAP / 2
    bands = Bands(outer, ((mid - road, mid + road, ROAD_GREY), (-hw, hw, LINE_BLACK),
                          (gap - hw, gap + hw, LINE_BLACK)))
    return outer, inner, floor, bands


def race_city(texel: float = 0.005) -> Track:
    outer, _, floor, bands = _race_city_parts(texel)
    return Track("race_city", outer, RACE_CITY_LINE_WIDTH, floor, list(RACE_CITY_POSES), bands)


def race_city_inner(texel: float = 0.005) -> Track:
    _, inner, floor, bands = _race_city_parts(texel)
    return Track("race_city_inner", inner, RACE_CITY_LINE_WIDTH, floor,
                 list(RACE_CITY_INNER_POSES), bands)


def random_track(seed: int, texel: float = 0.005, min_radius: float = 1.0,
                 line_width: float = RACE_CITY_LINE_WIDTH) -> Track:
    """A smooth star-shaped closed line (radius 2.5-4.5 m, harmonics 2-5), seeded."""
    rng = np.random.default_rng(seed)
    phi = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    for _ in range(1000):
        r0 = rng.uniform(2.5, 4.5)
        r = np.full_like(phi, r0)
        for k in range(2, 6):
            r += r0 * rng.uniform(0, 0.25 / k) * np.cos(k * phi + rng.uniform(0, 2 * np.pi))
        xy = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
        d1 = np.gradient(xy, axis=0)
        d2 = np.gradient(d1, axis=0)
        curv = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(*d1.T) ** 3
        if 1.0 / curv.max() >= min_radius:
            break
    else:  # pragma: no cover - the bounds above make this practically impossible
        raise TrackError(f"no random track with radius of curvature >= {min_radius} m")
    coarse = Centreline(xy)
    line = Centreline(coarse.point_at(np.arange(0, coarse.length, 0.01))[0])
    floor = render_floor([(line, line_width)], line, RACE_CITY_ROAD_WIDTH, texel)
    floor.image.setflags(write=False)
    xy0, yaw0 = line.point_at(0.0)
    road = RACE_CITY_ROAD_WIDTH / 2
    bands = Bands(line, ((-road, road, ROAD_GREY), (-line_width / 2, line_width / 2, LINE_BLACK)))
    return Track(f"random:{seed}", line, line_width, floor,
                 [Pose(float(xy0[0]), float(xy0[1]), float(yaw0), "start")], bands)


def track_from_drawing(path: str | FsPath, scale: float, dark: int = 100) -> Track:
    """A track from a picture of the line: pixels darker than ``dark`` are line, others road.

    The centreline is traced from the dark pixel nearest the picture's bottom-middle, heading
    counter-clockwise around the drawing's centre; it must close on itself.
    """
    from linefollow.common.imageio import read_grey

    if not (MIN_DRAWING_SCALE <= scale <= MAX_DRAWING_SCALE):
        raise TrackError(f"--scale (metres per pixel of the drawing) must be between "
                         f"{MIN_DRAWING_SCALE} and {MAX_DRAWING_SCALE}")
    grey = read_grey(path)
    mask = grey < dark
    n_dark = int(np.count_nonzero(mask))
    if n_dark < 10:
        raise TrackError(f"{path}: no dark line found (no pixel darker than {dark})")
    if n_dark > MAX_LINE_PIXELS:
        raise TrackError(f"{path}: {n_dark:,} of its pixels are dark, more than the "
                         f"{MAX_LINE_PIXELS:,} of a line drawing; a track is one thin dark line on "
                         "a light ground")
    h, w = grey.shape
    _check_floor_size(path, w, h, scale)
    _check_one_line(path, mask, scale)
    # uint8 from the start: np.where of two ints is int64, 512 MB for an 8000 x 8000 drawing
    image = np.where(mask, np.uint8(LINE_BLACK), np.uint8(ROAD_GREY))
    texel = scale
    if scale > 0.005:  # keep texels at 5 mm or finer
        f = int(math.ceil(scale / 0.005))
        image = np.repeat(np.repeat(image, f, axis=0), f, axis=1)
        texel = scale / f
    floor = Floor(image, 0.0, h * scale, texel)
    floor.image.setflags(write=False)
    line, width = _trace_centreline(mask, scale, str(path))
    xy0, yaw0 = line.point_at(0.0)
    return Track(FsPath(path).name, line, width, floor,
                 [Pose(float(xy0[0]), float(xy0[1]), float(yaw0), "start")],
                 curvature_span=TRACED_CURVATURE_SPAN)


# Over +-0.1 m a traced ring of radius 0.6 m has the limit of its true radius (5.47 s a lap;
# +-0.02 m: 5.36 s, each vertex alone: 6.83 s), and wider spans change it by under 1 %.
TRACED_CURVATURE_SPAN = 0.1


# Bounds on a drawing's scale: finer than 0.1 mm a pixel or coarser than 1 m a pixel is a slip of the
# finger (a line of 69 mm would be 690 or 0.07 pixels wide), and the tracer's work grows as 1/scale.
MIN_DRAWING_SCALE = 1e-4
MAX_DRAWING_SCALE = 1.0
# The floor texture of a drawing has texels of at most 5 mm; this many at the most (64 MB).
MAX_FLOOR_TEXELS = 8192 * 8192
# The dark pixels of a drawing at the most: the tracer holds their coordinates (32 bytes each, and
# as much again while it finds the start), so this bounds it near 0.5 GB; an all-dark 8000 x 8000
# drawing took 3.6 GB. A 69 mm line drawn 140 pixels wide round a 10 m loop has 2.8 M.
MAX_LINE_PIXELS = 2**23
# The cells of _check_one_line's grid (about 35 mm) a drawing's dark pixels may touch: its flood
# fill is Python, 20 s and 0.9 GB for a dot in every cell of a 40 m floor; 2**17 cells are a line
# of 1.5-4.5 km.
MAX_LINE_CELLS = 2**17


def _check_floor_size(path, w: int, h: int, scale: float) -> None:
    f = max(1, int(math.ceil(scale / 0.005)))
    if (w * f) * (h * f) > MAX_FLOOR_TEXELS:
        raise TrackError(f"{path}: at {scale} m a pixel the drawing covers {w * scale:.1f} x "
                         f"{h * scale:.1f} m, a floor of more than {MAX_FLOOR_TEXELS:,} texels of "
                         "5 mm; give a smaller --scale or a smaller drawing")


def _check_one_line(path, mask: np.ndarray, scale: float) -> None:
    """One closed line: the dark pixels, on a grid of about half a line width, are one shape."""
    cell = max(1, int(round(0.035 / scale)))
    h, w = mask.shape
    pad = np.zeros((-(-h // cell) * cell, -(-w // cell) * cell), bool)
    pad[:h, :w] = mask
    coarse = pad.reshape(pad.shape[0] // cell, cell, pad.shape[1] // cell, cell).any(axis=(1, 3))
    cells = int(np.count_nonzero(coarse))
    if cells > MAX_LINE_CELLS:
        raise TrackError(f"{path}: its dark pixels are spread over {cells:,} patches of "
                         f"{cell * scale * 1000:.0f} mm, more than one line of a few km; a track "
                         "is one thin dark line on a light ground")
    left = {(int(r), int(c)) for r, c in zip(*np.nonzero(coarse))}
    shapes = []
    while left:
        todo, size = [left.pop()], 0
        while todo:
            r, c = todo.pop()
            size += 1
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (r + dr, c + dc) in left:
                        left.remove((r + dr, c + dc))
                        todo.append((r + dr, c + dc))
        shapes.append(size)
    big = [n for n in shapes if n >= 10]   # specks of a few cells are dirt, not a second line
    if len(big) > 1:
        raise TrackError(f"{path}: the drawing has {len(big)} separate dark lines; a track is one "
                         "closed line (erase the others)")


def _trace_centreline(mask: np.ndarray, scale: float, what: str) -> tuple[Centreline, float]:
    h, w = mask.shape
    rows, cols = np.nonzero(mask)
    xs, ys = (cols + 0.5) * scale, (h - rows - 0.5) * scale   # pixel centres, y up
    centre = np.array([xs.mean(), ys.mean()])
    bottom = np.argmin((ys - ys.min()) * 10 + np.abs(xs - centre[0]))
    p = np.array([xs[bottom], ys[bottom]])

    def dark_at(q):
        c = np.floor(q[..., 0] / scale).astype(int)
        r = np.floor(h - q[..., 1] / scale).astype(int)
        ok = (c >= 0) & (c < w) & (r >= 0) & (r < h)
        return ok & mask[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)]

    # Heading: counter-clockwise around the centre of the drawing.
    radial = p - centre
    heading = np.arctan2(radial[1], radial[0]) + np.pi / 2
    step = max(scale, 0.005)
    offsets = np.linspace(-0.3, 0.3, int(0.6 / (scale / 2)) + 1)
    pts, widths = [], []
    for _ in range(int(4 * (h + w) * scale / step) + 1000):
        normal = np.array([-np.sin(heading), np.cos(heading)])
        probe = p + offsets[:, None] * normal
        on = dark_at(probe)
        if not on.any():
            raise TrackError(f"{what}: lost the line while tracing it at ({p[0]:.2f}, {p[1]:.2f}) m")
        # The run of dark samples containing (or nearest) the current point.
        idx = np.nonzero(on)[0]
        mid = len(offsets) // 2
        near = idx[np.argmin(np.abs(idx - mid))]
        # the run's ends: the light samples either side of it (a loop over a wide dark run took
        # 25 s for an all-dark drawing)
        gaps = np.flatnonzero(~on)
        k = int(np.searchsorted(gaps, near))
        lo = gaps[k - 1] + 1 if k > 0 else 0
        hi = gaps[k] - 1 if k < len(gaps) else len(on) - 1
        if lo == 0 and hi == len(on) - 1:   # dark across the whole probe: no line to follow
            raise TrackError(f"{what}: dark across all {offsets[-1] - offsets[0]:.1f} m at "
                             f"({p[0]:.2f}, {p[1]:.2f}) m: a track is a thin dark line")
        p = p + (offsets[lo] + offsets[hi]) / 2 * normal
        widths.append(offsets[hi] - offsets[lo] + scale)
        pts.append(p.copy())
        if len(pts) > 20:
            back = pts[-10] if len(pts) > 10 else pts[0]
            d = p - back
            heading = np.arctan2(d[1], d[0])
        if len(pts) > 50 and np.hypot(*(p - pts[0])) < 2 * step:
            break
        p = p + step * np.array([np.cos(heading), np.sin(heading)])
    else:
        raise TrackError(f"{what}: the traced line does not close on itself")
    coarse = Centreline(np.array(pts))
    # Smooth the traced points a little (pixel noise), then resample evenly.
    k = 5
    sm = np.array(pts)
    sm = sum(np.roll(sm, i, axis=0) for i in range(-k, k + 1)) / (2 * k + 1)
    coarse = Centreline(sm)
    line = Centreline(coarse.point_at(np.arange(0, coarse.length, 0.01))[0])
    return line, float(np.median(widths))


BUILTIN = {"race_city": race_city, "race_city_inner": race_city_inner}


def track_names() -> list[str]:
    return [*BUILTIN, "random:SEED", "PATH.png (with --scale)"]


def load_track(spec: str, scale: float | None = None) -> Track:
    """A track by name (``race_city``, ``race_city_inner``, ``random:SEED``) or PNG file."""
    if spec in BUILTIN:
        return BUILTIN[spec]()
    m = re.fullmatch(r"random[:\-](\d+)", spec)
    if m:
        return random_track(int(m.group(1)))
    if spec.lower().endswith(".png"):
        if not FsPath(spec).is_file():
            raise TrackError(not_a(spec))
        if scale is None:
            raise TrackError(f"{spec}: a drawing needs --scale METRES_PER_PIXEL")
        return track_from_drawing(spec, scale)
    raise TrackError(f"unknown track {spec!r}; choose one of: {', '.join(track_names())}")
