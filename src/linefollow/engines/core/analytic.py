"""The analytic camera renderer: a row's pixels from the line's geometry, not from texels.

A built-in floor is a set of bands across one reference centreline: the followed line, a second
line, the road, each the floor points whose signed distance u from the reference (left positive)
lies in a closed interval; where no band holds, the floor is ``base`` grey. Near the robot the
reference is one segment of its polyline, taken as the circle through the segment's first vertex
and its neighbours (a straight where they are collinear). On a circle of centre C a floor point
P lies in a band exactly when |P - C|^2 lies between two squares, and along an image row
P = A + p D, so each pixel costs a quadratic in p and two comparisons per band: no texture read,
no square root.

The texture (``track.render_floor``) stays the reference, and the only renderer for drawings.
The two differ by a pixel at a band's edge where a texel boundary falls differently, at the road's
edge (painted on a 4x coarser grid), and where a row reaches past the segment's circle onto a
segment that curves otherwise (a straight meeting an arc); docs/benchmarks.md gives the measured
tolerance. ``_kernels._analytic_rows`` computes the same numbers, operation for operation.
"""

from __future__ import annotations

import numpy as np

from linefollow.world.track import BEYOND_ROAD, Bands, Centreline, TrackError
from linefollow.world.trig import sincos

# A vertex whose circle is wider than this is a straight (also when its neighbours are collinear):
# pixels are tested in float32 (8 a vector), where |P - C|^2 of a wider circle would lose its
# precision. A 100 m circle departs from its tangent by 0.1 mm across a row of 0.3 m.
STRAIGHT_RADIUS = 100.0
# The bands a floor may have: the compiled renderer tests exactly this many per pixel (unused
# ones are empty), so that its pixel loop has no inner loop and vectorises.
BANDS = 3


class Geometry:
    """Per segment of a floor's reference: its circle (or straight) and each band's bounds on
    the quadratic a row's pixels are tested with."""

    def __init__(self, floor: Bands):
        if len(floor.bands) > BANDS:
            raise TrackError(f"the analytic renderer draws at most {BANDS} bands, not "
                             f"{len(floor.bands)}")
        line = floor.reference
        self.line = line
        empty = [(np.inf, -np.inf, floor.base)] * (BANDS - len(floor.bands))
        bands = (*floor.bands, *empty)
        self.values = np.array([v for _, _, v in bands], dtype=np.uint8)
        self.base = int(floor.base)
        prev = np.roll(line.points, 1, axis=0)
        nxt = np.roll(line.points, -1, axis=0)
        cx, cy, radius, side = _circles(prev, line.points, nxt)
        self.circle = radius <= STRAIGHT_RADIUS
        self.cx = np.where(self.circle, cx, 0.0)
        self.cy = np.where(self.circle, cy, 0.0)
        self.lo = np.empty((len(line), BANDS), np.float32)   # float32: see render
        self.hi = np.empty((len(line), BANDS), np.float32)
        with np.errstate(invalid="ignore"):   # inf - inf on straights and empty bands: unused
            for b, (u_lo, u_hi, _) in enumerate(bands):
                self.lo[:, b], self.hi[:, b] = _bounds(u_lo, u_hi, radius, side, self.circle)


def _circles(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Circumcircles of triangles (a, b, c): centre, radius (inf when collinear), and the side
    of the turn a -> b -> c (+1 left: the centre lies left of the line)."""
    bx, by = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    cx, cy = c[:, 0] - a[:, 0], c[:, 1] - a[:, 1]
    cross = bx * cy - by * cx
    safe = np.where(cross == 0, 1.0, cross)
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    ux = (cy * b2 - by * c2) / (2 * safe)
    uy = (bx * c2 - cx * b2) / (2 * safe)
    radius = np.where(cross == 0, np.inf, np.hypot(ux, uy))
    return a[:, 0] + ux, a[:, 1] + uy, radius, np.where(cross >= 0, 1.0, -1.0)


def _bounds(u_lo: float, u_hi: float, radius, side, circle):
    """The band u in [u_lo, u_hi] as bounds on the quadratic: u itself on a straight, |P - C|^2
    on a circle (distance R - u from the centre on a left turn, R + u on a right turn)."""
    near = np.where(side > 0, radius - u_hi, radius + u_lo)
    far = np.where(side > 0, radius - u_lo, radius + u_hi)
    empty = far < 0
    lo = np.where(empty, np.inf, np.maximum(near, 0.0) ** 2)
    hi = np.where(empty, -np.inf, far * far)
    return np.where(circle, lo, u_lo), np.where(circle, hi, u_hi)


def geometry_of(track) -> Geometry:
    """The analytic geometry of a track's floor; a TrackError for a floor that has none."""
    if track.bands is None:
        raise TrackError(f"{track.name}: the analytic renderer needs a built-in or random track; "
                         "a drawing is seen through its texture (--camera-renderer texture)")
    if len(track.bands.reference) != len(track.line):
        # The walks start from the robot's own segment: the numbering must be the line's.
        raise ValueError("a floor's reference must have the followed line's vertex numbering")
    return Geometry(track.bands)


def render(camera, geom: Geometry, x, y, yaw, hint: np.ndarray, own: np.ndarray,
           limit: int, portable: bool) -> np.ndarray:
    """Grey images (N, height, width) of robots at poses (N,), from the geometry.

    ``hint`` (N,) is where each robot's walk (``along``) to the reference segment of its first
    row that sees the floor starts (any integer: it is wrapped onto the loop), and is set to
    that segment. Each further row's segment is the one its middle lies along, walked to from
    the row before's. A walk that ends more than ``limit`` segments (``reach``) from the robot's
    own segment ``own`` (the nearest to its axle; the reference shares the line's vertex
    numbering) is walked again from there. ``portable``: the heading's sine and cosine from
    trig's own.
    """
    n, (h, w) = len(x), camera.shape
    s, c = sincos(yaw, portable)
    p = np.arange(w, dtype=np.float32)
    out = np.full((n, h, w), geom.base, np.uint8)
    j = np.asarray(hint, dtype=np.int64).copy()
    line = geom.line
    half = (w - 1) / 2.0
    kept = False
    for r in range(h):
        if not camera.row_any_hit[r]:
            out[:, r] = BEYOND_ROAD
            continue
        gx, gy0, dy = camera.row_x[r], camera.row_y0[r], camera.row_dy[r]
        ax = x + c * gx - s * gy0
        ay = y + s * gx + c * gy0
        dxp, dyp = -s * dy, c * dy
        mid = np.stack([ax + half * dxp, ay + half * dyp], axis=1)
        j = along(line, mid, j)
        d = np.abs(j - own)
        far = np.minimum(d, len(line) - d) > limit
        if far.any():
            j[far] = along(line, mid[far], own[far])
        if not kept:
            hint[:] = j
            kept = True
        # The pixels' quadratic in float32, as the compiled renderer tests 8 pixels at a time.
        qa, qb, qc = (v.astype(np.float32)[:, None] for v in _quadratic(geom, line, j, ax, ay,
                                                                        dxp, dyp))
        q = (qa * p + qb) * p + qc
        row = out[:, r]
        for b in range(len(geom.values)):
            on = (geom.lo[j, b][:, None] <= q) & (q <= geom.hi[j, b][:, None])
            row[on] = geom.values[b]
        if not camera.row_all_hit[r]:
            row[:, ~camera.hits[r]] = BEYOND_ROAD
    return out


def along(line: Centreline, points: np.ndarray, start: np.ndarray) -> np.ndarray:
    """For points (N, 2), the segment of ``line`` whose span each one's projection falls in
    (0 <= t < the segment's length, t along it), walked to from segments ``start`` one segment
    at a time, at most once round the loop; where the walk would turn back (a point beyond the
    end of one segment and before the start of the next, outside a bend) it stops.

    Not the nearest segment's walk of ``Centreline.project``: one dot product per segment, and
    from the last frame's segment mostly one test, where the nearest-point walk tests both
    neighbours too (2-3 tests). It can end one segment from the nearest on the inside of a
    bend, where the two segments' circles are the same bend.
    """
    pts, tdir, tlen = line.points, line.seg_dir, line.seg_len
    m = len(pts)
    j = np.asarray(start, dtype=np.int64) % m
    step = np.zeros(len(j), dtype=np.int64)
    walking = np.arange(len(j))
    for _ in range(m):
        if not len(walking):
            break
        k = j[walking]
        t = (points[walking, 0] - pts[k, 0]) * tdir[k, 0] + (points[walking, 1] - pts[k, 1]) * tdir[k, 1]
        back = t < 0.0
        fwd = ~back & (t >= tlen[k])
        turn = (back & (step[walking] == 1)) | (fwd & (step[walking] == -1))
        back &= ~turn
        fwd &= ~turn
        j[walking[back]] = np.where(k[back] > 0, k[back] - 1, m - 1)
        j[walking[fwd]] = np.where(k[fwd] + 1 < m, k[fwd] + 1, 0)
        step[walking[back]] = -1
        step[walking[fwd]] = 1
        walking = walking[back | fwd]
    return j


def reach(camera, geom: Geometry) -> int:
    """How many reference segments from the robot's own a row's nearest may lie: the farthest
    floor point the camera sees, plus half a metre, over the shortest segment."""
    far = np.hypot(camera.row_x[:, None], camera.row_y0[:, None]
                   + camera.row_dy[:, None] * np.array([0.0, camera.cfg.width - 1.0]))
    metres = float(far[camera.row_any_hit].max(initial=0.0)) + 0.5
    return int(np.ceil(metres / geom.line.seg_len.min()))


def _quadratic(geom: Geometry, line: Centreline, j, ax, ay, dxp, dyp):
    """(a, b, c) with pixel p's quadratic (a p + b) p + c: |P - C|^2 on a circle, u on a straight."""
    ex, ey = ax - geom.cx[j], ay - geom.cy[j]
    px, py = line.points[j, 0], line.points[j, 1]
    tx, ty = line.seg_dir[j, 0], line.seg_dir[j, 1]
    circle = geom.circle[j]
    qa = np.where(circle, dxp * dxp + dyp * dyp, 0.0)
    qb = np.where(circle, 2.0 * (ex * dxp + ey * dyp), tx * dyp - ty * dxp)
    qc = np.where(circle, ex * ex + ey * ey, tx * (ay - py) - ty * (ax - px))
    return qa, qb, qc
