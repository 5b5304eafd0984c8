"""Axisymmetric tool surfaces from a meridian profile of lines and arcs (conventions:
``surface``).

AxisymmetricProfile
    A surface of revolution about ``axis`` from a G1-continuous profile in the meridian
    half-plane (ρ ≥ 0, z) of line segments (``Line``) and circular arcs (``Arc``). The left
    of the direction of travel is outside the body, so a closed profile runs clockwise round
    the body. The 3D closest point lies in the meridian half-plane of x, so the 2D closest
    point on the profile gives g and n = n_ρ e_ρ + n_z e_z. The 2D distance has the Hessian
    k t⊗t with t the meridian tangent at the foot and k = κ_m/(1 + κ_m g) (0 on a line,
    ±1/d on an arc whose centre is at distance d); the hoop term of the 3D Hessian is
    g_ρ/ρ = n_ρ/ρ (the principal-curvature formula with the hoop curvature n_ρ/ρ_foot, since
    ρ = ρ_foot + g n_ρ). On the axis (ρ → 0) the hoop term is its limit, the ρρ-entry
    k t_ρ² of the 2D Hessian, and e_ρ is a fixed direction: no NaN.
    Ends: an open profile must end either on the axis (perpendicular to it: a smooth pole;
    or at an angle: a conical apex, whose 3D closest point is the apex point itself) or with
    a line segment, which is extended to infinity (a ray): tools are unbounded (a die's flat
    top, a punch's shank), so g, n and K stay exact and smooth beyond the drawn end, and a
    profile divides the half-plane into body and outside. A closed profile has no ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..core.errors import SceneError
from .surface import RAY_LENGTH_TO_DRAW, TWO_PI, Surface, _inverse, _lift, _vector, frame


def _left(t: np.ndarray) -> np.ndarray:
    """The left normal of a direction of travel t in the (ρ, z) plane: outside the body."""
    return np.array([-t[1], t[0]])


@dataclass(frozen=True)
class Line:
    """A straight profile segment from `start` to `end`, points (ρ, z) [mm]."""

    start: tuple[float, float]
    end: tuple[float, float]

    @property
    def p0(self) -> np.ndarray:
        return np.asarray(self.start, dtype=float)

    @property
    def p1(self) -> np.ndarray:
        return np.asarray(self.end, dtype=float)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0))

    def tangent(self, at_end: bool) -> np.ndarray:
        return (self.p1 - self.p0) / self.length

    def min_rho(self) -> float:
        return min(self.start[0], self.end[0])

    def reversed(self) -> Line:
        return Line(self.end, self.start)

    def offset(self, distance: float, where: str) -> Line:
        shift = distance * _left(self.tangent(False))
        return Line(tuple(self.p0 + shift), tuple(self.p1 + shift))

    def discretise(self, size: float, length_before: float = 0.0,
                   length_after: float = 0.0) -> np.ndarray:
        t = self.tangent(False)
        s = np.linspace(-length_before, self.length + length_after,
                        max(1, math.ceil((self.length + length_before + length_after) / size)) + 1)
        return self.p0 + s[:, None] * t

    def project(self, P: np.ndarray, rays: tuple[bool, bool], tol: float):
        """Per point: unsigned distance D, which end is nearest when the foot is not interior
        (−1 interior, 0 start, 1 end), foot, and the interior g, n2, k."""
        t = self.tangent(False)
        s = (P - self.p0) @ t
        lo = -np.inf if rays[0] else 0.0
        hi = np.inf if rays[1] else self.length
        end = np.where(s < lo - tol, 0, np.where(s > hi + tol, 1, -1))
        foot = self.p0 + np.clip(s, lo, hi)[:, None] * t
        nu = _left(t)
        g = (P - self.p0) @ nu
        return (np.linalg.norm(P - foot, axis=1), end, foot, g,
                np.broadcast_to(nu, P.shape), np.zeros(len(P)))


@dataclass(frozen=True)
class Arc:
    """A circular profile arc: `center` (ρ, z) [mm], `radius` [mm], from `start_angle` [deg,
    from +ρ towards +z] through `sweep` [deg]: > 0 counterclockwise (with the outside on the
    left, the body is then outside the circle: a concave fillet), < 0 clockwise (convex)."""

    center: tuple[float, float]
    radius: float
    start_angle: float
    sweep: float

    @property
    def c(self) -> np.ndarray:
        return np.asarray(self.center, dtype=float)

    def _point(self, angle_deg: float) -> np.ndarray:
        a = math.radians(angle_deg)
        return self.c + self.radius * np.array([math.cos(a), math.sin(a)])

    @property
    def p0(self) -> np.ndarray:
        return self._point(self.start_angle)

    @property
    def p1(self) -> np.ndarray:
        return self._point(self.start_angle + self.sweep)

    @property
    def length(self) -> float:
        return self.radius * math.radians(abs(self.sweep))

    @property
    def convex(self) -> bool:
        return self.sweep < 0.0

    def tangent(self, at_end: bool) -> np.ndarray:
        a = math.radians(self.start_angle + (self.sweep if at_end else 0.0))
        s = math.copysign(1.0, self.sweep)
        return s * np.array([-math.sin(a), math.cos(a)])

    def min_rho(self) -> float:
        u = (180.0 - self.start_angle) * math.copysign(1.0, self.sweep) % 360.0
        if u <= abs(self.sweep):                     # the arc passes its leftmost point
            return self.center[0] - self.radius
        return min(self.p0[0], self.p1[0])

    def reversed(self) -> Arc:
        return Arc(self.center, self.radius, self.start_angle + self.sweep, -self.sweep)

    def offset(self, distance: float, where: str) -> Arc:
        radius = self.radius + (distance if self.convex else -distance)
        if radius <= 0.0:
            kind = "convex" if self.convex else "concave"
            raise SceneError("distance", distance, f"not smaller than the radius "
                             f"{self.radius} of the {kind} arc {where}")
        return Arc(self.center, radius, self.start_angle, self.sweep)

    def discretise(self, size: float, length_before: float = 0.0,
                   length_after: float = 0.0) -> np.ndarray:
        m = max(math.ceil(self.length / size), math.ceil(abs(self.sweep) / 15.0), 1)
        a = np.radians(np.linspace(self.start_angle, self.start_angle + self.sweep, m + 1))
        return self.c + self.radius * np.stack([np.cos(a), np.sin(a)], axis=1)

    def project(self, P: np.ndarray, rays: tuple[bool, bool], tol: float):
        v = P - self.c
        d = np.linalg.norm(v, axis=1)
        ok = d > 1e-14 * self.radius                    # the centre: a medial point, k = 0
        a0 = math.radians(self.start_angle)
        e = np.where(ok[:, None], v / np.where(ok, d, 1.0)[:, None], [math.cos(a0), math.sin(a0)])
        span = math.radians(abs(self.sweep))
        if span >= TWO_PI - 1e-12:
            interior = np.ones(len(P), dtype=bool)
        else:
            u = np.mod((np.arctan2(v[:, 1], v[:, 0]) - a0) * math.copysign(1.0, self.sweep),
                       TWO_PI)
            eps = tol / self.radius
            interior = (u <= span + eps) | (u >= TWO_PI - eps)
        foot = self.c + self.radius * e
        D = np.abs(d - self.radius)
        d_start = np.linalg.norm(P - self.p0, axis=1)
        d_end = np.linalg.norm(P - self.p1, axis=1)
        end = np.where(interior, -1, np.where(d_start <= d_end, 0, 1))
        foot = np.where((end == 0)[:, None], self.p0, np.where((end == 1)[:, None], self.p1, foot))
        D = np.where(end == 0, d_start, np.where(end == 1, d_end, D))
        inv_d = _inverse(d, ok)
        if self.convex:
            return D, end, foot, d - self.radius, e, inv_d
        return D, end, foot, self.radius - d, -e, -inv_d


Segment = Line | Arc


class ProfilePath:
    """Turtle construction of a G1 profile: from `start` (ρ, z) [mm] with `heading` [deg, from
    +ρ towards +z], ``line(length)`` goes straight, ``arc(radius, turn)`` turns by `turn` [deg]
    (> 0 to the left: counterclockwise). Consecutive segments are tangent by construction."""

    def __init__(self, start: Sequence[float], heading: float):
        self.point = np.asarray(start, dtype=float)
        self.heading = float(heading)
        self.segments: list[Segment] = []

    @property
    def direction(self) -> np.ndarray:
        h = math.radians(self.heading)
        return np.array([math.cos(h), math.sin(h)])

    def line(self, length: float) -> ProfilePath:
        if length > 0.0:
            end = self.point + length * self.direction
            self.segments.append(Line(tuple(self.point), tuple(end)))
            self.point = end
        return self

    def arc(self, radius: float, turn: float) -> ProfilePath:
        if turn != 0.0:
            left = _left(self.direction)
            center = self.point + (radius if turn > 0 else -radius) * left
            start_angle = self.heading - 90.0 if turn > 0 else self.heading + 90.0
            arc = Arc(tuple(center), radius, start_angle, turn)
            self.segments.append(arc)
            self.point = arc.p1
            self.heading += turn
        return self


class AxisymmetricProfile(Surface):
    """Surface of revolution about `axis` through `origin` of a G1 profile in the meridian
    half-plane (ρ ≥ 0, z): a list of Line and Arc segments, each starting where the previous
    one ends and tangent to it, with the outside of the body on the left of the direction of
    travel. Open ends must lie on the axis (a pole, or a conical apex) or be line segments,
    which are extended to infinity. See the module docstring for g, n and K."""

    def __init__(self, segments: Sequence[Segment], origin: ArrayLike = (0.0, 0.0, 0.0),
                 axis: ArrayLike = (0.0, 0.0, 1.0)):
        self.segments = list(segments)
        self.origin = _vector("origin", origin)
        self.axis = _vector("axis", axis, unit=True)
        if not self.segments:
            raise SceneError("segments", segments, "a profile needs at least one segment")
        coords = [abs(c) for s in self.segments for c in (*s.p0, *s.p1)]
        self.scale = max(1.0, *coords)
        self.tol = 1e-11 * self.scale
        for k, s in enumerate(self.segments):
            if isinstance(s, Line) and s.length <= self.tol:
                raise SceneError(f"segments[{k}]", s, "a line needs a positive length")
            if isinstance(s, Arc) and not (s.radius > 0.0 and 0.0 < abs(s.sweep) <= 360.0):
                raise SceneError(f"segments[{k}]", s, "an arc needs radius > 0 and "
                                 "0 < |sweep| <= 360")
            if s.min_rho() < -self.tol:
                raise SceneError(f"segments[{k}]", s, "crosses the axis (ρ < 0)")
        for k in range(len(self.segments) - 1):
            self._check_joint(k, k + 1)
        first, last = self.segments[0], self.segments[-1]
        self.closed = bool(np.linalg.norm(last.p1 - first.p0) <= 1e3 * self.tol)
        self.rays = [[False, False] for _ in self.segments]
        # pseudo-normal at each end, for feet at an end point (G1 joints and apices)
        self.end_normals = [[_left(s.tangent(False)), _left(s.tangent(True))]
                            for s in self.segments]
        if self.closed:
            self._check_joint(len(self.segments) - 1, 0)
        else:
            self._classify_end(0, at_end=False)
            self._classify_end(len(self.segments) - 1, at_end=True)
        self._a, self._e1, _ = frame(self.axis)
        # as closest_2d reads them: per segment its rays (a tuple) and its end normals (S, 2, 2)
        self._rays = [tuple(r) for r in self.rays]
        self._end_normals = np.array(self.end_normals, dtype=float)

    def _check_joint(self, k: int, m: int) -> None:
        a, b = self.segments[k], self.segments[m]
        if np.linalg.norm(a.p1 - b.p0) > 1e3 * self.tol:
            raise SceneError(f"segments[{m}]", b, f"does not start where segment {k} ends "
                             f"({tuple(a.p1)})")
        if np.linalg.norm(a.tangent(True) - b.tangent(False)) > 1e-8:
            raise SceneError(f"segments[{m}]", b, f"not tangent to segment {k} (the profile "
                             "must be G1 continuous)")

    def _classify_end(self, k: int, at_end: bool) -> None:
        s = self.segments[k]
        p = s.p1 if at_end else s.p0
        t = s.tangent(at_end)
        nu = _left(t)
        if abs(p[0]) <= 1e3 * self.tol:              # on the axis: a pole or an apex
            if abs(nu[1]) < 1e-8:
                raise SceneError(f"segments[{k}]", s, "ends on the axis tangent to it")
            self.end_normals[k][int(at_end)] = np.array([0.0, math.copysign(1.0, nu[1])])
            return
        outward = t if at_end else -t                # direction of the extension
        if not isinstance(s, Line) or outward[0] < -1e-12:
            raise SceneError(f"segments[{k}]", s, "an open profile must end on the axis or "
                             "with a line that, extended to infinity, stays off the axis")
        self.rays[k][int(at_end)] = True

    @property
    def apex_ends(self) -> list[tuple[int, bool]]:
        """Ends on the axis at an angle (conical apices)."""
        out = []
        if not self.closed:
            for k, at_end in ((0, False), (len(self.segments) - 1, True)):
                s = self.segments[k]
                p = s.p1 if at_end else s.p0
                if abs(p[0]) <= 1e3 * self.tol and abs(s.tangent(at_end)[1]) > 1e-12:
                    out.append((k, at_end))
        return out

    def closest_2d(self, P: np.ndarray):
        """The meridian field at points P (n, 2) = (ρ, z): g, n2, k, foot2, segment index.

        Every segment gives its clamped distance; the nearest wins, feet interior to a
        segment preferred on round-off ties (at G1 joints the end-point region has zero
        width), the earlier segment on exact ties. A foot at an end point (only an apex, in
        exact arithmetic) is the distance to that point, signed by the end's pseudo-normal:
        g = ±|w|, n2 = w/g, k = 1/g. The segments are projected side by side and only the
        winners' end feet are resolved: a third of the time of a segment-by-segment update
        of the nearest so far, the same numbers (docs/performance.md, the drape)."""
        n = len(P)
        projected = [seg.project(P, self._rays[s], self.tol)
                     for s, seg in enumerate(self.segments)]
        D, end, foot, g, n2, k = (np.stack([r[i] for r in projected]) for i in range(6))
        key = D + np.where(end < 0, 0.0, self.tol)
        feature = np.argmin(key, axis=0)           # the first minimum: the earlier segment
        at = (feature, np.arange(n))
        D, end, foot, g, n2, k = D[at], end[at], foot[at], g[at], n2[at], k[at]
        m = end >= 0
        if np.any(m):
            w = P[m] - foot[m]
            normal = self._end_normals[feature[m], end[m]]
            sign = np.where(np.sum(w * normal, axis=1) >= 0.0, 1.0, -1.0)
            ok = D[m] > 1e-14 * self.scale
            g[m] = sign * D[m]
            n2[m] = np.where(ok[:, None], w * (sign / np.where(ok, D[m], 1.0))[:, None], normal)
            k[m] = np.where(ok, 1.0 / np.where(ok, g[m], 1.0), 0.0)
        return g, n2, k, foot, feature

    def _closest(self, x):
        v = x - self.origin
        z = v @ self._a
        vp = v - z[:, None] * self._a
        rho = np.linalg.norm(vp, axis=1)
        on_axis = rho <= 1e-14 * self.scale
        e_rho = np.where(on_axis[:, None], self._e1, vp / np.where(on_axis, 1.0, rho)[:, None])
        g, n2, k, foot2, feature = self.closest_2d(np.stack([rho, z], axis=1))
        return _lift(self.origin, self._a, e_rho, rho, on_axis, g, n2, k, foot2, feature)

    def as_profile(self) -> AxisymmetricProfile:
        return self

    def polyline(self, size: float, extent: float = RAY_LENGTH_TO_DRAW) -> np.ndarray:
        """The profile as points (ρ, z) about `size` [mm] apart; rays drawn up to a distance
        `extent` from the origin (at least one `size`)."""
        pieces = []
        for k, s in enumerate(self.segments):
            lengths = [0.0, 0.0]
            for which in (0, 1):
                if self.rays[k][which]:
                    p = s.p1 if which else s.p0
                    t = s.tangent(bool(which)) * (1.0 if which else -1.0)
                    pt = p @ t
                    disc = pt * pt - p @ p + extent * extent
                    lengths[which] = max(size, -pt + math.sqrt(disc)) if disc > 0 else size
            pts = s.discretise(size, *lengths)
            pieces.append(pts if not pieces else pts[1:])
        out = np.concatenate(pieces)
        return out[:-1] if self.closed else out

    def triangulate(self, size, extent=RAY_LENGTH_TO_DRAW):
        """Revolve the polyline with one ring of points per profile point (a single point on
        the axis); triangles (A, B, C), (A, C, D) of each quad have the normal t × e_θ, which
        is the left (outward) normal of the profile."""
        prof = self.polyline(size, extent)
        n_theta = max(12, math.ceil(TWO_PI * prof[:, 0].max() / size))
        theta = np.linspace(0.0, TWO_PI, n_theta, endpoint=False)
        ring = np.cos(theta)[:, None] * self._e1 + np.sin(theta)[:, None] * np.cross(self._a,
                                                                                     self._e1)
        on_axis = prof[:, 0] <= 1e3 * self.tol
        points, index = [], []
        count = 0
        for (r, z), axial in zip(prof, on_axis, strict=True):
            if axial:
                points.append((self.origin + z * self._a)[None, :])
                index.append(np.full(n_theta, count))
                count += 1
            else:
                points.append(self.origin + z * self._a + r * ring)
                index.append(count + np.arange(n_theta))
                count += n_theta
        tris = []
        m = len(prof) if self.closed else len(prof) - 1
        nxt = np.roll(np.arange(n_theta), -1)
        for i in range(m):
            j = (i + 1) % len(prof)
            A, B = index[i], index[j]
            C, D = B[nxt], A[nxt]
            if not on_axis[j]:
                tris.append(np.stack([A, B, C], axis=1))
            if not on_axis[i]:
                tris.append(np.stack([A, C, D], axis=1))
        return np.concatenate(points), np.concatenate(tris)


def offset(profile: Surface, distance: float, flip: bool = False) -> AxisymmetricProfile:
    """The surface at constant normal `distance` [mm] on the outside of `profile` (an
    AxisymmetricProfile or a primitive: anything with ``as_profile()``; the level
    set g = distance; negative: inside): lines shift along their normal, convex arcs grow and
    concave ones shrink by the distance (an error if one would vanish). With ``flip=True`` the
    body is on the other side: the female counterpart of a male tool with a clearance, whose
    gap is distance − g_male wherever the offset is within reach (no arc vanished). Conical
    apices (ends on the axis at an angle) cannot be offset by arcs and lines alone."""
    profile = profile.as_profile()
    if profile.apex_ends and distance != 0.0:
        raise SceneError("profile", profile.apex_ends, "a conical apex has no offset made of "
                         "lines and arcs")
    segments = [s.offset(distance, f"segments[{k}]") for k, s in enumerate(profile.segments)]
    if flip:
        segments = [s.reversed() for s in reversed(segments)]
    return AxisymmetricProfile(segments, profile.origin, profile.axis)
