"""The format-free HD (lane-level) map of thesis 4.3.1, in the same local metric frame as SDMap.

Layers, as in the thesis's HD map model (4.3.1, "HD Map Model"):
- lanes: one single-direction lane each (a Lanelet2 lanelet / CommonRoad lanelet), with left and
  right boundary polylines in driving direction, the kind of each boundary, routing successors /
  predecessors and lateral neighbours;
- segments: the lanes of one driving direction in a section, ordered right to left;
- sections: a stretch of constant lane count holding 1 (one-way) or 2 (opposite) segments;
- roads: chains of sections between two intersections or terminals;
- intersections: clusters of lanes where the topology branches or lanes cross.

Readers (lanelet2_reader, commonroad_reader) produce the lanes; src.maps.hd_structure groups
them into the upper layers. Coordinates are metres: UTM (``epsg``) minus ``origin``; ``epsg = 0``
means the file has no usable geo-reference and the coordinates are the file's own local ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from src.geometry.polyline import arc_length, point_at
from src.maps.components import UnionFind
from src.maps.errors import MapFormatError
from src.maps.sd_map import MAX_ABS_COORD_M

LANE_LINE, ROAD_BORDER, VIRTUAL = "lane_line", "road_border", "virtual"
BOUNDARY_KINDS = (LANE_LINE, ROAD_BORDER, VIRTUAL)


def _polyline_length(p: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def resample_fraction(poly: np.ndarray, n: int) -> np.ndarray:
    """``n`` points at equal arc-length fractions of ``poly`` (both ends kept)."""
    poly = np.asarray(poly, dtype=float)
    s = arc_length(poly)
    if s[-1] <= 0:
        return np.repeat(poly[:1], n, axis=0)
    return point_at(poly, s, np.linspace(0.0, s[-1], n))


@dataclass(frozen=True)
class HDLane:
    """One single-direction lane. Boundaries run in driving direction (left/right as seen driving).

    ``id`` is the file's lanelet id; a Lanelet2 lanelet drivable both ways gives two lanes, ``id``
    and ``-id`` (inverted geometry), each the other's ``twin``."""

    id: int
    left: np.ndarray                       # (N, 2)
    right: np.ndarray                      # (M, 2)
    left_kind: str = LANE_LINE             # 'lane_line' | 'road_border' | 'virtual'
    right_kind: str = LANE_LINE
    successors: tuple[int, ...] = ()
    predecessors: tuple[int, ...] = ()
    left_neighbour: int | None = None      # lane sharing the left boundary
    right_neighbour: int | None = None     # lane sharing the right boundary
    left_neighbour_opposite: bool = False  # the left neighbour drives the other way
    right_neighbour_opposite: bool = False
    in_intersection: bool = False
    road_id: int = -1
    section_id: int = -1
    segment_id: int = -1
    intersection_id: int = -1
    twin: int | None = None                # same surface driven the other way (Lanelet2 two-way lanelet)
    subtype: str = ""                      # the file's lane type (e.g. 'road', 'highway', 'urban')

    def centerline(self, n: int | None = None) -> np.ndarray:
        """(n, 2) midpoints of the two boundaries sampled at equal arc-length fractions."""
        if n is None:
            n = max(len(self.left), len(self.right), 2)
        return 0.5 * (resample_fraction(self.left, n) + resample_fraction(self.right, n))

    def polygon(self) -> np.ndarray:
        """(P, 2) closed ring: right boundary forward, left boundary backward, first point repeated."""
        ring = np.concatenate([self.right, self.left[::-1]])
        return np.concatenate([ring, ring[:1]])

    @property
    def length(self) -> float:
        return _polyline_length(self.centerline())

    def neighbours(self) -> tuple[int, ...]:
        return tuple(n for n in (self.right_neighbour, self.left_neighbour) if n is not None)


@dataclass(frozen=True)
class HDSegment:
    """Lanes of one driving direction in a section, ordered right to left."""

    id: int
    section_id: int
    lane_ids: tuple[int, ...]


@dataclass(frozen=True)
class HDSection:
    """A stretch of constant lane count. ``segment_ids[0]`` drives along the road's direction,
    ``segment_ids[1]`` (when present) against it (one-way sections: see ``forward``)."""

    id: int
    road_id: int
    segment_ids: tuple[int, ...]
    forward: bool = True                   # False: a one-way section driven against its road's direction


@dataclass(frozen=True)
class HDRoad:
    """Sections in order along the road; ``ends`` = (intersection at the start, at the end), -1 = terminal."""

    id: int
    section_ids: tuple[int, ...]
    ends: tuple[int, int] = (-1, -1)


@dataclass(frozen=True)
class HDIntersection:
    id: int
    polygon: np.ndarray                    # (K, 2) closed ring
    lane_ids: tuple[int, ...]
    road_ids: tuple[int, ...]

    @property
    def centroid(self) -> np.ndarray:
        return polygon_centroid(self.polygon)


def polygon_centroid(ring: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon (vertex mean if degenerate)."""
    p = np.asarray(ring, dtype=float)
    x, y = p[:, 0], p[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    a = cross.sum() / 2.0
    if abs(a) < 1e-9:
        return p.mean(axis=0)
    return np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / (6.0 * a)


def _dedupe(lines: list[np.ndarray]) -> list[np.ndarray]:
    """Drop polylines that repeat another one geometrically (either direction), 1 cm tolerance."""
    seen, out = set(), []
    for p in lines:
        a, b = tuple(np.round(p[0], 2)), tuple(np.round(p[-1], 2))
        key = (min(a, b), max(a, b), round(_polyline_length(p), 1))
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


@dataclass
class HDMap:
    lanes: dict[int, HDLane]
    segments: dict[int, HDSegment] = field(default_factory=dict)
    sections: dict[int, HDSection] = field(default_factory=dict)
    roads: dict[int, HDRoad] = field(default_factory=dict)
    intersections: dict[int, HDIntersection] = field(default_factory=dict)
    epsg: int = 0
    origin: np.ndarray = field(default_factory=lambda: np.zeros(2))
    source: str = ""
    name: str = ""

    def __post_init__(self) -> None:
        self.origin = np.asarray(self.origin, dtype=float)
        self.validate()

    # ---- checks ----------------------------------------------------------------------------
    def validate(self) -> None:
        where = self.source or self.name or "HDMap"
        if not self.lanes:
            raise MapFormatError(f"{where}: no vehicle lanes (expected at least one drivable lane)")
        for k, lane in self.lanes.items():
            if k != lane.id:
                raise MapFormatError(f"{where}: lane key {k} holds lane {lane.id}")
            for side in ("left", "right"):
                p = np.asarray(getattr(lane, side))
                if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
                    raise MapFormatError(f"{where}: lane {lane.id} {side} boundary has shape {p.shape}; "
                                         "expected finite (N>=2, 2)")
                if np.abs(p).max() > MAX_ABS_COORD_M:
                    raise MapFormatError(f"{where}: lane {lane.id} {side} boundary reaches {np.abs(p).max():.3g} m; "
                                         f"expected local coordinates within +-{MAX_ABS_COORD_M:g} m")
                kind = getattr(lane, f"{side}_kind")
                if kind not in BOUNDARY_KINDS:
                    raise MapFormatError(f"{where}: lane {lane.id} {side}_kind {kind!r}; "
                                         f"expected one of {BOUNDARY_KINDS}")
            refs = [("successor", r) for r in lane.successors] + [("predecessor", r) for r in lane.predecessors]
            refs += [(f"{s}_neighbour", r) for s, r in (("left", lane.left_neighbour), ("right", lane.right_neighbour),
                                                         ("twin", lane.twin)) if r is not None]
            for what, r in refs:
                if r not in self.lanes:
                    raise MapFormatError(f"{where}: lane {lane.id} {what} {r} is not a vehicle lane of the map")
            if lane.road_id != -1 and lane.road_id not in self.roads:
                raise MapFormatError(f"{where}: lane {lane.id} references missing road {lane.road_id}")
            if lane.intersection_id != -1 and lane.intersection_id not in self.intersections:
                raise MapFormatError(f"{where}: lane {lane.id} references missing intersection {lane.intersection_id}")
        for s in self.segments.values():
            if s.section_id not in self.sections:
                raise MapFormatError(f"{where}: segment {s.id} references missing section {s.section_id}")
            for r in s.lane_ids:
                if r not in self.lanes:
                    raise MapFormatError(f"{where}: segment {s.id} references missing lane {r}")
        for s in self.sections.values():
            if s.road_id not in self.roads or not 1 <= len(s.segment_ids) <= 2:
                raise MapFormatError(f"{where}: section {s.id} has road {s.road_id} / segments {s.segment_ids}; "
                                     "expected an existing road and 1 or 2 segments")
            for r in s.segment_ids:
                if r not in self.segments:
                    raise MapFormatError(f"{where}: section {s.id} references missing segment {r}")
        for road in self.roads.values():
            for r in road.section_ids:
                if r not in self.sections:
                    raise MapFormatError(f"{where}: road {road.id} references missing section {r}")
            for r in road.ends:
                if r != -1 and r not in self.intersections:
                    raise MapFormatError(f"{where}: road {road.id} ends at missing intersection {r}")
        for x in self.intersections.values():
            for r in x.lane_ids:
                if r not in self.lanes:
                    raise MapFormatError(f"{where}: intersection {x.id} references missing lane {r}")
            for r in x.road_ids:
                if r not in self.roads:
                    raise MapFormatError(f"{where}: intersection {x.id} references missing road {r}")

    # ---- queries ---------------------------------------------------------------------------
    def bounds(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        pts = np.concatenate([p for lane in self.lanes.values() for p in (lane.left, lane.right)])
        return pts.min(axis=0) - margin, pts.max(axis=0) + margin

    def road_polygons(self) -> list[np.ndarray]:
        """Closed rings of every lane outside intersections (twins drawn once)."""
        return [ln.polygon() for ln in self._unique_lanes() if not ln.in_intersection]

    def intersection_polygons(self, include_junctions: bool = False) -> list[np.ndarray]:
        """Closed rings of the intersection areas; lane-less junctions (roads meeting without
        intersection lanes, see hd_structure) only when ``include_junctions``."""
        return [x.polygon for x in self.intersections.values() if x.lane_ids or include_junctions]

    def lane_lines(self, include_intersections: bool = False) -> list[np.ndarray]:
        """Painted lines (boundaries of kind 'lane_line'), each once."""
        return self._boundaries(LANE_LINE, include_intersections)

    def road_borders(self, include_intersections: bool = True) -> list[np.ndarray]:
        return self._boundaries(ROAD_BORDER, include_intersections)

    def lane_counts(self) -> dict[int, tuple[int, int]]:
        """Per section: (lanes along the road direction, lanes against it)."""
        out = {}
        for s in self.sections.values():
            n = [len(self.segments[g].lane_ids) for g in s.segment_ids]
            out[s.id] = (n[0], n[1] if len(n) > 1 else 0)
        return out

    def routing_successors(self) -> dict[int, tuple[int, ...]]:
        """The lane routing graph as adjacency: lane id -> the lanes one may drive on to."""
        return {k: lane.successors for k, lane in self.lanes.items()}

    def routing_components(self) -> list[set[int]]:
        """Weakly connected components of the routing graph, counting lateral neighbours and twins
        as connected (lane changes, same surface), largest first."""
        uf = UnionFind(self.lanes)
        for lane in self.lanes.values():
            for r in lane.successors + lane.neighbours() + ((lane.twin,) if lane.twin is not None else ()):
                uf.union(lane.id, r)
        return uf.components()

    def road_centerline(self, road_id: int) -> np.ndarray:
        """(K, 2) polyline along the road's direction: between the two directions' lanes, or the
        middle of the segment for one-way sections, sections concatenated."""
        parts = []
        for sid in self.roads[road_id].section_ids:
            parts.append(self.section_centerline(sid))
        out = [parts[0]]
        for p in parts[1:]:
            out.append(p[1:] if np.linalg.norm(p[0] - out[-1][-1]) < 1e-6 else p)
        return np.concatenate(out)

    def section_centerline(self, section_id: int) -> np.ndarray:
        sec = self.sections[section_id]
        fwd = [self.lanes[k] for k in self.segments[sec.segment_ids[0]].lane_ids]
        n = max(max(len(ln.left), len(ln.right)) for ln in fwd)
        n = max(n, int(np.ceil(max(ln.length for ln in fwd))) + 1)   # ours: <= 1 m spacing
        if len(sec.segment_ids) == 1:
            mid = 0.5 * (resample_fraction(fwd[0].right, n) + resample_fraction(fwd[-1].left, n))
            return mid if sec.forward else mid[::-1]
        back = [self.lanes[k] for k in self.segments[sec.segment_ids[1]].lane_ids]
        a = resample_fraction(fwd[-1].left, n)
        b = resample_fraction(back[-1].left[::-1], n)
        return 0.5 * (a + b)

    def transformed(self, R: np.ndarray, t: np.ndarray) -> HDMap:
        """The map moved by x -> R x + t (R a 2x2 rotation)."""
        R, t = np.asarray(R, float), np.asarray(t, float)
        f = lambda p: np.asarray(p) @ R.T + t
        lanes = {k: replace(v, left=f(v.left), right=f(v.right)) for k, v in self.lanes.items()}
        xs = {k: replace(v, polygon=f(v.polygon)) for k, v in self.intersections.items()}
        return HDMap(lanes, dict(self.segments), dict(self.sections), dict(self.roads), xs, self.epsg,
                     self.origin.copy(), self.source, self.name)

    # ---- helpers ---------------------------------------------------------------------------
    def _unique_lanes(self) -> list[HDLane]:
        return [ln for ln in self.lanes.values() if ln.twin is None or ln.id > ln.twin]

    def _boundaries(self, kind: str, include_intersections: bool) -> list[np.ndarray]:
        lines = []
        for ln in self.lanes.values():
            if ln.in_intersection and not include_intersections:
                continue
            for p, k in ((ln.left, ln.left_kind), (ln.right, ln.right_kind)):
                if k == kind:
                    lines.append(np.asarray(p, float))
        return _dedupe(lines)
