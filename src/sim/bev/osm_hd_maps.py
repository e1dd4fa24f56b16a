"""Plausible HD maps synthesised from real OSM road networks, as extra BEV-world training maps (ours).

The BEV world (src.sim.bev.world; thesis 4.3.2, 4.4.1) renders frames from real HD maps only, and
of its two training maps only one has intersections. This module turns real SD road networks
(OSM extracts, src.maps.osm_reader) into Lanelet2 HD maps with the machinery of thesis
4.3.1 / 4.3.3, so the world can render many more junctions:

1. crop: square windows of ``crop_m`` around the extract's densest intersection clusters (greedy,
   windows at least ``min_separation`` x crop_m apart, up to ``crops_per_source`` per extract;
   a window needs ``min_intersections``); edges crossing the window border are cut there (new
   terminals), joints re-merged, the largest connected component kept;
   Ways of the ``wide_classes`` with the OSM default lane count (1+1, or 1 one-way: most OSM
   ways carry no lanes tag) get 2 lanes per direction with probability ``wide_prob`` (0: off),
   drawn per OSM way id, so a map also has lane lines between lanes of one direction (painted
   dashed by the world, src.sim.bev.layout) as the real maps do;
2. model: the SD-relative HD map model M_HD = {M_SD, Theta} of the crop (thesis 4.3.1,
   src.runtime.maplite2.hdmap.model) with the MapLite prior's means and variances (thesis 4.3.3,
   src.runtime.maplite2.hdmap.prior; fitted on the BEV world's train maps only, so nothing of the
   val / held-out maps leaks in);
3. Theta: mean + ``sigma_scale`` x prior sigma x a smooth deviation. Along each SD edge the knot
   deviations are a first-order autoregression over arc length (correlation exp(-ds / corr_m));
   a share ``shared`` of the variance is one lateral shift common to all boundaries of a knot
   (most of the prior's variance is the SD line's offset, which moves the road, not its width),
   the rest is per boundary. Lane widths (neighbouring boundary offsets) are then clipped to
   ``lane_width_m`` around the knot's mean offset; port parameters are drawn independently and
   clipped (``port_d`` to [port_d_min_m, the prior's PORT_MAX_FRAC of the edge], ``port_a`` to
   +-port_a_max_rad, ``port_r`` / ``port_l`` to [0.5, 1.5] x their mean); optionally
   (``clear_ports``, off by default) each port distance is then raised until the port lies clear of
   the other arms (bigger junctions, closer to the CommonRoad maps' convention);
4. export: src.runtime.maplite2.hdmap.lanelet2_export.export_lanelet2 writes ``<root>/<name>.osm``, which
   src.maps.hd_loader reads like any other HD map (lanes, borders, intersections), and a
   ``manifest.json`` lists every map (source, window, seed, counts, export warnings). Two kinds
   of intersection lanelets are then removed from the file (ours): those lanelet2 still turns
   around on load (bounds that cross; they have no routing links anyway) and tight turns whose
   centreline crosses the end of a road lane of another arm: src.maps.hd_structure would
   make that whole road lane an intersection lane (its crossing rule), labelling tens of metres
   of road as junction. A removed turn is one manoeuvre fewer; every arm stays connected.

``synthesise`` writes the maps; ``generate_world`` (``python simulate.py world=bev_osm``) writes
them if needed and renders the BEV world with them added to the train split (val and held-out
untouched). Everything is deterministic per seed.
"""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from src.maps.errors import MapFormatError
from src.maps.hd_structure import (
    segments_cross,  # the crossing rule the HD structure applies
)
from src.maps.osm_reader import DRIVABLE, merge_joints, read_osm
from src.maps.sd_map import SDMap, SDNode, resample_polyline
from src.runtime.maplite2.hdmap.fit import PORT_MAX_FRAC
from src.runtime.maplite2.hdmap.model import HDMapModel
from src.runtime.maplite2.hdmap.prior import MapLitePrior
from src.utils.atomic import atomic_write_text

MANIFEST = "manifest.json"
FORMAT, VERSION = "bev_osm_hd_maps", 1
# ours: service ways (driveways, parking aisles) would add many tiny junctions no HD map has
DEFAULT_HIGHWAYS = tuple(sorted(DRIVABLE - {"service"}))


@dataclass(frozen=True)
class SynthParams:
    crop_m: float = 300.0                 # ours: window side (Karlsruhe's train map is ~400 x 300 m)
    crops_per_source: int = 6             # ours: windows per extract at most
    min_intersections: int = 4            # ours: a window with fewer junctions is not worth rendering
    min_separation: float = 0.8           # ours: window centres at least this x crop_m apart
    min_edge_m: float = 5.0               # ours: pieces cut at the window border shorter than this are dropped
    highways: tuple = DEFAULT_HIGHWAYS
    sigma_scale: float = 0.35             # ours: fraction of the prior's sigma drawn (its full sigma is mostly SD error)
    shared: float = 0.8                   # ours: variance share of the common lateral shift per knot
    corr_m: float = 40.0                  # ours: correlation length of the deviations along an edge
    lane_width_m: tuple = (2.75, 4.5)     # ours: clip range of every sampled lane width
    port_d_min_m: float = 0.5             # ours
    port_a_max_rad: float = 0.35          # ours: ~20 deg
    clear_ports: bool = False             # ours: raise port distances clear of the other arms (clear_ports; off:
                                          # held-out intersection up, road and lane lines down, experiments/README)
    wide_classes: tuple = ("primary", "secondary", "tertiary")   # ours: highway classes whose 1+1 / 1 lane
    wide_prob: float = 1.0                # ways are widened to 2+2 / 2 lanes with this probability per OSM way
                                          # (module doc; 0 keeps OSM's lane counts: lane-line IoU down,
                                          # configs/world/bev_osm.yaml)


def _params(values: dict | None) -> SynthParams:
    values = dict(values or {})
    names = {f.name for f in fields(SynthParams)}
    unknown = set(values) - names
    if unknown:
        raise ValueError(f"osm_maps.params: unknown parameter(s) {sorted(unknown)}; expected some of {sorted(names)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    p = replace(SynthParams(), **values)
    lo, hi = p.lane_width_m
    if not (0 < lo <= hi):
        raise ValueError(f"osm_maps.params.lane_width_m: {p.lane_width_m}; expected [min, max] with 0 < min <= max")
    if not 0 <= p.wide_prob <= 1:
        raise ValueError(f"osm_maps.params.wide_prob: {p.wide_prob}; expected a probability in [0, 1]")
    if p.crop_m <= 0 or p.crops_per_source < 1 or not (0 <= p.shared <= 1) or p.corr_m <= 0:
        raise ValueError(f"osm_maps.params: crop_m {p.crop_m}, crops_per_source {p.crops_per_source}, shared "
                         f"{p.shared}, corr_m {p.corr_m}; expected crop_m > 0, crops >= 1, 0 <= shared <= 1, corr_m > 0")
    return p


# ---- 1. windows ------------------------------------------------------------------------------
def choose_windows(sd: SDMap, p: SynthParams) -> list[np.ndarray]:
    """Window centres (2,), densest intersection clusters first (deterministic: ties by position)."""
    deg = sd.degree()
    xy = np.array([sd.nodes[n].xy for n in sorted(sd.nodes) if deg[n] >= 3]).reshape(-1, 2)
    if not len(xy):
        return []
    half = p.crop_m / 2
    inside = (np.abs(xy[:, None, :] - xy[None, :, :]) <= half).all(-1)   # candidate centre i holds node j
    count = inside.sum(1)
    order = np.lexsort((xy[:, 1], xy[:, 0], -count))
    out = []
    for i in order:
        if count[i] < p.min_intersections or len(out) == p.crops_per_source:
            break
        c = xy[inside[i]].mean(0)   # centred on its cluster rather than on one junction
        if all(np.abs(c - o).max() >= p.min_separation * p.crop_m for o in out):
            out.append(c)
    return out


def _inside_runs(poly: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[tuple[np.ndarray, bool, bool]]:
    """Pieces of ``poly`` inside the box [lo, hi] (at 1 m resolution where it crosses the border):
    (points, starts at poly[0], ends at poly[-1])."""
    ins = ((poly >= lo) & (poly <= hi)).all(1)
    if ins.all():
        return [(poly, True, True)]
    dense = resample_polyline(poly, 1.0)
    dense[0], dense[-1] = poly[0], poly[-1]
    ins = ((dense >= lo) & (dense <= hi)).all(1)
    runs, start = [], None
    for i, v in enumerate(list(ins) + [False]):
        if v and start is None:
            start = i
        elif not v and start is not None:
            runs.append((dense[start:i], start == 0, i == len(dense)))
            start = None
    return runs


def crop_sd_map(sd: SDMap, centre: np.ndarray, p: SynthParams, source: str = "") -> SDMap:
    """The SD map inside the square window of side ``p.crop_m`` at ``centre``: border-cut edges end
    at new terminals, joints re-merged, largest connected component."""
    lo, hi = np.asarray(centre) - p.crop_m / 2, np.asarray(centre) + p.crop_m / 2
    nodes = {}
    edges = []
    next_node = max(sd.nodes) + 1
    for e in sd.edges:
        for pts, at_u, at_v in _inside_runs(e.polyline, lo, hi):
            if len(pts) < 2 or np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() < p.min_edge_m:
                continue
            ends = []
            for keep, nid, xy in ((at_u, e.u, pts[0]), (at_v, e.v, pts[-1])):
                if keep:
                    nodes[nid] = sd.nodes[nid]
                    ends.append(nid)
                else:
                    nodes[next_node] = SDNode(next_node, np.asarray(xy, float), "terminal")
                    ends.append(next_node)
                    next_node += 1
            edges.append(replace(e, id=len(edges), u=ends[0], v=ends[1], polyline=np.asarray(pts, float)))
    if not edges:
        raise MapFormatError(f"{source or sd.source}: no road inside the window at {np.round(centre, 1).tolist()}")
    out = SDMap(nodes, edges, sd.epsg, sd.origin.copy(), source or sd.source)
    return merge_joints(out).largest_component()


def widen_lanes(sd: SDMap, p: SynthParams, seed: int) -> SDMap:
    """``wide_classes`` ways with the default lane count widened with probability ``wide_prob`` (per way)."""
    if p.wide_prob <= 0 or not p.wide_classes:
        return sd
    edges = []
    for e in sd.edges:
        wide = (e.highway in p.wide_classes and e.lanes_forward == 1 and e.lanes_backward in (0, 1)
                and np.random.default_rng([seed, 3, max(e.osm_way_id, 0)]).random() < p.wide_prob)
        edges.append(replace(e, lanes_forward=2, lanes_backward=2 * e.lanes_backward) if wide else e)
    return SDMap(sd.nodes, edges, sd.epsg, sd.origin.copy(), sd.source)


# ---- 3. Theta --------------------------------------------------------------------------------
def _ar1(rng: np.random.Generator, s: np.ndarray, corr_m: float, n: int) -> np.ndarray:
    """(len(s), n) unit-variance deviations, correlated exp(-|ds| / corr_m) along arc length s."""
    z = np.empty((len(s), n))
    z[0] = rng.standard_normal(n)
    for k in range(1, len(s)):
        rho = np.exp(-(s[k] - s[k - 1]) / corr_m)
        z[k] = rho * z[k - 1] + np.sqrt(1 - rho ** 2) * rng.standard_normal(n)
    return z


def sample_theta(model: HDMapModel, p: SynthParams, seed: int) -> np.ndarray:
    """Theta from the model's prior mean / var with smooth, clipped deviations (module doc, step 3)."""
    theta = model.mean.copy()
    sd = np.sqrt(model.var) * p.sigma_scale
    lo_w, hi_w = p.lane_width_m
    for eid in sorted(model.edges):
        ek = model.edges[eid]
        rng = np.random.default_rng([seed, 1, eid])
        cols = np.concatenate([ek.rb[:, None], ek.lines, ek.lb[:, None]], axis=1)   # (K, L + 2) right to left
        z = _ar1(rng, ek.s, p.corr_m, cols.shape[1] + 1)
        dev = sd[cols] * (np.sqrt(p.shared) * z[:, :1] + np.sqrt(1 - p.shared) * z[:, 1:])
        off = model.mean[cols] + dev
        # clip lane widths, keeping each knot's mean offset (the sampled road's lateral position)
        w = np.clip(np.diff(off, axis=1), lo_w, hi_w)
        rebuilt = np.concatenate([np.zeros((len(off), 1)), np.cumsum(w, axis=1)], axis=1)
        theta[cols] = rebuilt + (off.mean(1) - rebuilt.mean(1))[:, None]
    for port in model.ports:
        rng = np.random.default_rng([seed, 2, port.index])
        i_d, i_a, i_r, i_l = port.params
        z = rng.standard_normal(4)
        t = model.mean[list(port.params)] + sd[list(port.params)] * z
        cap = max(PORT_MAX_FRAC * model.frames[port.edge].length, p.port_d_min_m)
        theta[i_d] = np.clip(t[0], p.port_d_min_m, cap)
        theta[i_a] = np.clip(t[1], -p.port_a_max_rad, p.port_a_max_rad)
        for i, v in ((i_r, t[2]), (i_l, t[3])):
            m = abs(model.mean[i])
            theta[i] = np.clip(v, 0.5 * m, 1.5 * m)
    return clear_ports(model, theta) if p.clear_ports else theta


def _inside_arm(points: np.ndarray, u: np.ndarray, right: float, left: float) -> bool:
    """Whether any of ``points`` (node-relative) lies on the arm leaving the node along unit ``u``
    with carriageway ``right`` / ``left`` of its SD line: the closed half-strip s >= 0, -right <= t <= left."""
    s = points @ u
    t = points @ np.array([-u[1], u[0]])
    return bool(np.any((s >= 0) & (t >= -right) & (t <= left)))


def _bearing_vector(model: HDMapModel, port) -> np.ndarray:
    b = model.port_bearing(port)
    return np.array([np.cos(b), np.sin(b)])


def clear_ports(model: HDMapModel, theta: np.ndarray, step_m: float = 0.25) -> np.ndarray:
    """``theta`` with every port distance raised, in ``step_m`` steps up to the edge's cap, until the
    port line (centre and both ends) lies outside every other arm, taken as the half-strip from the
    node as wide as that arm's own port line (port_r / port_l: the road's mouth with its kerb flare).

    Why (ours, off by default): the prior's port distance is a linear fit in the crossing lane count
    on Karlsruhe, whose junctions join 1+1 roads (degree 3: 2.9 m + 0.29 m per crossing lane), so the
    widened 2+2 OSM roads get ports inside the crossing road and junctions a few metres across: their
    BEV junction cells lie a median 1.6-2.7 m from the nearest road cell, against 5.1 m on held-out
    Starnberg and 12.2 m on val Anglet. On the maps' own GT-fitted ports (exact SD maps) the rule
    raises 8 of Starnberg's 22, none of Anglet's 4 and 56 of Karlsruhe's 95 (median 3.4 m): it is the
    CommonRoad maps' convention more than Karlsruhe's. Arms are straight from the node along their
    SD bearing; a port's own angle port_a is left out.
    """
    theta = np.asarray(theta, float).copy()
    for node, order in model.intersections.items():
        ports = [model.ports[i] for i in order]
        arms = [(_bearing_vector(model, port), theta[port.params[2]], theta[port.params[3]]) for port in ports]
        for k, port in enumerate(ports):
            i_d = port.params[0]
            u, right, left = arms[k]
            n_left = np.array([-u[1], u[0]])
            cap = max(PORT_MAX_FRAC * model.frames[port.edge].length, theta[i_d])
            d = theta[i_d]
            while d < cap:
                line = d * u + np.array([[0.0, 0.0], [-right, -right], [left, left]]) * n_left
                if not any(_inside_arm(line, *arms[j]) for j in range(len(ports)) if j != k):
                    break
                d = min(d + step_m, cap)
            theta[i_d] = d
    return theta


# ---- 4. files --------------------------------------------------------------------------------
def _km(sd: SDMap) -> float:
    return round(sd.total_length() / 1000, 3)


def crossing_connectors(hd, road_ids: set[int], connector_ids: set[int]) -> set[int]:
    """Connector lanelets whose centreline crosses a road lane's centreline (module doc, step 4)."""
    out = set()
    for rid in road_ids:
        ln = hd.lanes.get(rid)
        if ln is None or not ln.in_intersection:
            continue
        c = ln.centerline()
        for cid in connector_ids:
            o = hd.lanes.get(cid)
            if o is not None and cid not in ln.successors + ln.predecessors and segments_cross(c, o.centerline()):
                out.add(cid)
    return out


def _drop_lanelets(path: Path, ids: set[int]) -> None:
    """Remove the lanelet relations ``ids`` from a Lanelet2 OSM file (their virtual bounds stay, unused)."""
    tree = ET.parse(path)
    root = tree.getroot()
    keep = {str(i) for i in ids}
    for rel in list(root.findall("relation")):
        if rel.get("id") in keep:
            root.remove(rel)
    tmp = path.with_name(f".{path.name}.tmp")
    tree.write(tmp, encoding="utf-8", xml_declaration=True)
    tmp.replace(path)


def synthesise_source(name: str, path, prior: MapLitePrior, out_dir: Path, p: SynthParams, seed: int) -> list[dict]:
    """All windows of one OSM extract as Lanelet2 maps ``<out_dir>/<name>_<k>.osm``; their manifest entries."""
    from src.maps.hd_loader import load_hd_map
    from src.runtime.maplite2.hdmap.lanelet2_export import export_lanelet2

    sd_full = read_osm(path, highways=frozenset(p.highways))
    windows = choose_windows(sd_full, p)
    if not windows:
        n = sum(1 for d in sd_full.degree().values() if d >= 3)
        raise MapFormatError(f"{path}: no {p.crop_m:g} m window holds {p.min_intersections} intersections "
                             f"({n} in the extract's {sorted(p.highways)} roads); expected a road network "
                             "with junctions (or lower osm_maps.params.min_intersections)")
    entries = []
    for k, centre in enumerate(windows):
        t0 = time.time()
        map_name = f"{name}_{k}"
        sd = crop_sd_map(sd_full, centre, p, source=f"{path} window {k}")
        map_seed = int(np.random.default_rng([seed, k, *map(ord, name)]).integers(1 << 31))
        sd = widen_lanes(sd, p, map_seed)
        model, warnings = prior.model_for(sd)
        theta = sample_theta(model, p, map_seed)
        rep = export_lanelet2(model, out_dir / f"{map_name}.osm", theta=theta)
        hd = load_hd_map(rep.path, name=map_name)
        dropped, removed = set(rep.reoriented), set()
        for _ in range(3):   # a removal can change the clusters; rarely needs more than one pass
            dropped |= crossing_connectors(hd, set(rep.lanes.values()), set(rep.connectors.values()) - dropped)
            if dropped == removed:
                break
            _drop_lanelets(rep.path, dropped)
            removed = set(dropped)
            hd = load_hd_map(rep.path, name=map_name)
        entries.append({"name": map_name, "file": rep.path.name, "source": str(path), "window": {
            "centre": np.round(centre, 2).tolist(), "side_m": p.crop_m}, "seed": map_seed,
            "sd_intersections": sum(1 for d in sd.degree().values() if d >= 3), "sd_edges": len(sd.edges),
            "km": _km(sd), "multilane_edges": sum(max(e.lanes_forward, e.lanes_backward) >= 2 for e in sd.edges),
            "lanelets": rep.n_lanelets, "hd_lanes": len(hd.lanes),
            "hd_intersections": len(hd.intersections), "reoriented": len(rep.reoriented),
            "connectors_removed": len(dropped),
            "warnings": warnings + rep.warnings, "seconds": round(time.time() - t0, 2)})
    return entries


def synthesise(root: str, sources: dict, prior: str, params: dict | None = None, seed: int = 0,
               overwrite: bool = False) -> dict:
    """Write every source's HD maps and ``manifest.json`` into ``root``; returns the manifest.

    ``sources``: {name: OSM extract (.osm / .osm.bz2 / .osm.pbf)}; ``prior``: a MapLite prior JSON.
    A complete folder made with the same settings is not rewritten (``rewritten`` False in the
    returned dict, not in the file)."""
    if not sources:
        raise ValueError("osm_maps.sources: empty; expected {name: OSM extract path}")
    p = _params(params)
    out_dir = Path(root)
    settings = json.loads(json.dumps({"format": FORMAT, "version": VERSION, "seed": int(seed), "prior": str(prior),
                                      "sources": {k: str(v) for k, v in sources.items()}, "params": asdict(p)}))
    man_path = out_dir / MANIFEST
    if not overwrite and man_path.is_file():
        old = json.loads(man_path.read_text())
        if old.get("settings") == settings and all((out_dir / m["file"]).is_file() for m in old["maps"]):
            return {**old, "rewritten": False}
    prior_model = MapLitePrior.load(prior)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    maps = []
    for name, path in sources.items():
        if not Path(path).is_file():
            raise MapFormatError(f"osm_maps.sources.{name}: {path}: no such file (expected an OSM .osm, "
                                 ".osm.bz2 or .osm.pbf extract)")
        maps += synthesise_source(name, path, prior_model, out_dir, p, seed)
    manifest = {"settings": settings, "maps": maps, "seconds": round(time.time() - t0, 1),
                "totals": {"maps": len(maps), "km": round(sum(m["km"] for m in maps), 3),
                           "hd_intersections": sum(m["hd_intersections"] for m in maps)}}
    atomic_write_text(man_path, json.dumps(manifest, indent=1))   # written last: a folder without it is incomplete
    return {**manifest, "rewritten": True}


def generate_world(osm_maps: dict, maps: dict, split: dict, seed: int = 0, progress: bool = True,
                   overwrite: bool = False, **world) -> dict:
    """``python simulate.py world=bev_osm``: synthesise the OSM HD maps (``osm_maps`` = synthesise's
    arguments) and render the BEV world (src.sim.bev.world.generate) with them appended to the
    train split; val and held-out stay as configured (same maps, seeds and frames). Maps rewritten
    (new settings or prior) re-render the world. The prior file ``osm_maps["prior"]`` is read as
    it is (its error names `python train.py model=maplite_prior`); the simulate task fits it first
    when it is missing (src/tasks/requirements.py)."""
    from src.sim.bev.world import generate

    man = synthesise(seed=seed, **osm_maps)
    root = Path(osm_maps["root"])
    extra = {m["name"]: str(root / m["file"]) for m in man["maps"]}
    if progress:
        t = man["totals"]
        print(f"  osm hd maps: {t['maps']} maps, {t['hd_intersections']} intersections, {t['km']} km "
              f"({root})", flush=True)
    # appended after the split maps: those keep their job seeds, so val / held-out frames equal world=bev's
    # the world's own "same settings" check sees only the map paths: maps rewritten = world re-rendered
    summary = generate(maps=maps, split=split, seed=seed, progress=progress, extra_train=extra,
                       overwrite=overwrite or man["rewritten"], **world)
    summary["osm_maps"] = man["totals"]
    return summary
