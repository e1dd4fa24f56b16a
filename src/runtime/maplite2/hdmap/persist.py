"""Persistent HD maps (thesis 7.4.2 "Persistent Maps", beyond the thesis):
save an online HD map posterior after a traversal and load it as the prior of the next traversal.

File: JSON, ``format`` "maplite_hdmap_posterior", ``version`` 1, holding
- the model's structure key: ``knot_dist``, ``epsg``, per SD edge its id, end nodes, lane counts
  used by the model, knot count and ``key`` = SHA-1 of its polyline (mm, absolute UTM when the SD
  map is geo-referenced: local + origin, else local), lane counts and knot_dist; per SD node its
  ``key`` (its rounded absolute position); ``sd_key`` = SHA-1 over all of them;
- per parameter its type, edge, knot, line and port (the model's flat layout), the ports' (node,
  edge, end), and the posterior ``mean`` / ``var`` (float repr: bit-exact on reload);
- ``provenance`` (free-form: e.g. the traversal that produced it).

Loading against the prior model of the next traversal (``load_posterior(path, prior_model)``):
- same ``sd_key`` and layout: every mean and variance is the saved one (``ReuseReport.exact``);
- otherwise the SD maps overlap in part (e.g. a different local region of the same OSM data,
  whose local origin and edge ids differ): a knot parameter is reused where an SD edge with the
  same ``key`` exists (same geometry, lane counts and knots, so the same knot layout); a port
  parameter where the edge key, the end and the node key at that end all match; every other
  parameter keeps the prior (counts in the report);
- refused with ``PosteriorFormatError`` naming the file and field: another format or version,
  another ``knot_dist`` or ``epsg``, malformed arrays, or no SD edge in common ("made for another
  SD map").

Per-corner shapes (ours, beyond the thesis; src.runtime.maplite2.hdmap.model's per-corner mode): a
``corner`` parameter is stored with ``port`` = the port at its start (the left end of that port)
and ``knot`` = the port at its end (edge / line -1), and reused where both ports match (as ports
do). A prior model of the other corner mode has another layout: only the shared types are reused.

Ours: an edge traversed the other way round (u and v swapped) is not matched; a knot at an edge end
whose node changed between joint and non-joint keeps its offset along the new (joint-averaged)
normal.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from src.runtime.maplite2.hdmap.model import CORNER, KNOT_TYPES, PORT_TYPES, TYPES, HDMapModel
from src.utils.atomic import atomic_write_text
from src.utils.errors import MapliteError
from src.utils.json_files import check_header, read_json_file

FORMAT, VERSION = "maplite_hdmap_posterior", 1
COORD_DECIMALS = 3          # ours: mm; geometry keys of the same SD map agree far below this


class PosteriorFormatError(MapliteError, ValueError):
    """A posterior file that cannot be used: names the file, the field and the expected form."""


@dataclass
class ReuseReport:
    path: str
    exact: bool                       # the file was made for this very SD map and model layout
    params_reused: int
    params_total: int
    edges_reused: list[int] = field(default_factory=list)     # SD edge ids of the target model
    edges_prior: list[int] = field(default_factory=list)
    ports_reused: int = 0
    ports_total: int = 0

    @property
    def params_prior(self) -> int:
        return self.params_total - self.params_reused

    @property
    def message(self) -> str:
        how = "exact match" if self.exact else "partial overlap"
        return (f"{self.path}: {how}; {self.params_reused} of {self.params_total} parameters reused "
                f"(SD edges {len(self.edges_reused)} of {len(self.edges_reused) + len(self.edges_prior)}, "
                f"ports {self.ports_reused} of {self.ports_total}); the prior elsewhere")


# ---- structure keys ------------------------------------------------------------------------
def _absolute(model: HDMapModel, xy: np.ndarray) -> np.ndarray:
    xy = np.asarray(xy, float)
    return xy + model.sd.origin if model.sd.epsg else xy


def _sha(obj) -> str:
    return hashlib.sha1(json.dumps(obj, separators=(",", ":")).encode()).hexdigest()


def _coords(model: HDMapModel, xy) -> list:
    # + 0.0 turns -0.0 into 0.0 so that the key does not depend on the sign of a zero
    return (np.round(_absolute(model, xy), COORD_DECIMALS) + 0.0).tolist()


def edge_key(model: HDMapModel, eid: int) -> str:
    e = model.sd.edges[eid]
    return _sha({"polyline": _coords(model, e.polyline), "lanes": list(model.lane_counts[eid]),
                 "knot_dist": model.knot_dist})


def node_key(model: HDMapModel, nid: int) -> str:
    return _sha({"node": _coords(model, model.sd.nodes[nid].xy)})


def structure(model: HDMapModel) -> dict:
    """The model's structure key (module doc)."""
    edges = [{"id": int(e.id), "u": int(e.u), "v": int(e.v), "key": edge_key(model, e.id),
              "lanes": list(model.lane_counts[e.id]), "n_knots": len(model.edges[e.id].s)}
             for e in model.sd.edges]
    nodes = [{"id": int(n), "key": node_key(model, n)} for n in sorted(model.sd.nodes)]
    sd_key = _sha({"edges": [e["key"] for e in edges], "nodes": [n["key"] for n in nodes],
                   "knot_dist": model.knot_dist, "epsg": int(model.sd.epsg)})
    return {"knot_dist": model.knot_dist, "epsg": int(model.sd.epsg), "sd_key": sd_key, "edges": edges,
            "nodes": nodes}


def _param_keys(ptype, p_edge, p_knot, p_line, p_port, edge_keys: dict, ports: list, node_keys: dict) -> list:
    """A matching key per parameter: knots by (edge key, type, knot, line), ports by (edge key,
    end, node key, type)."""
    keys = []
    for t, e, k, j, p in zip(ptype, p_edge, p_knot, p_line, p_port):
        if t == CORNER:   # p: the port at its start, k: the port at its end (module doc)
            (n0, e0, d0), (_, e1, d1) = ports[p], ports[k]   # both ports at one node
            keys.append(("corner", node_keys[n0], edge_keys[e0], d0, edge_keys[e1], d1))
        elif t in PORT_TYPES:
            node, edge, end = ports[p]
            keys.append(("port", edge_keys[edge], end, node_keys[node], t))
        else:
            keys.append(("knot", edge_keys[e], t, k, j))
    return keys


def _layout(model: HDMapModel) -> dict[str, list[int]]:
    """The file's ``params`` lists of the model (corners encoded as in the module doc)."""
    port, knot = model.p_port.copy(), model.p_knot.copy()
    for c in model.corners:
        port[c.param], knot[c.param] = c.left_of, c.right_of
    return {"type": model.ptype.tolist(), "edge": model.p_edge.tolist(), "knot": knot.tolist(),
            "line": model.p_line.tolist(), "port": port.tolist()}


def _model_keys(model: HDMapModel, st: dict) -> list:
    ek = {e["id"]: e["key"] for e in st["edges"]}
    nk = {n["id"]: n["key"] for n in st["nodes"]}
    ports = [(p.node, p.edge, p.end) for p in model.ports]
    lay = _layout(model)
    return _param_keys(lay["type"], lay["edge"], lay["knot"], lay["line"], lay["port"], ek, ports, nk)


# ---- save ----------------------------------------------------------------------------------
def posterior_to_json(model: HDMapModel, provenance: dict | None = None) -> dict:
    model.check_theta(model.mean, "mean")
    model.check_theta(model.var, "var")
    return {"format": FORMAT, "version": VERSION, **structure(model),
            "ports": [{"node": int(p.node), "edge": int(p.edge), "end": int(p.end)} for p in model.ports],
            "params": _layout(model),
            "mean": model.mean.tolist(), "var": model.var.tolist(), "provenance": provenance or {}}


def save_posterior(model: HDMapModel, path, provenance: dict | None = None) -> Path:
    """Write the posterior ``model`` (its mean / var) to ``path`` (JSON; atomic rename)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise PosteriorFormatError(f"{path}: folder {path.parent} does not exist; expected an existing output folder")
    if not np.all(np.asarray(model.var) > 0):
        raise PosteriorFormatError(f"{path}: field 'var' has min {float(np.min(model.var))}; expected positive "
                                   "variances (load_posterior refuses anything else, so it is not written)")
    data = posterior_to_json(model, provenance)
    atomic_write_text(path, json.dumps(data, separators=(",", ":"), allow_nan=False))  # never half a posterior
    return path


# ---- load ----------------------------------------------------------------------------------
def _validate(data, where: str) -> int:
    def bad(fld, got, want):
        return PosteriorFormatError(f"{where}: field '{fld}' is {got!r}; expected {want}")

    check_header(data, where, FORMAT, VERSION, PosteriorFormatError, " (files of another version are not read)")
    for fld in ("sd_key", "edges", "nodes", "ports", "params", "mean", "var", "knot_dist", "epsg"):
        if fld not in data:
            raise bad(fld, None, "present (a file written by save_posterior)")
    params = data["params"]
    if not isinstance(params, dict) or set(params) != {"type", "edge", "knot", "line", "port"}:
        raise bad("params", type(params).__name__, "an object of int lists type / edge / knot / line / port")
    n = len(params["type"]) if isinstance(params["type"], list) else -1
    for k, v in params.items():
        if not isinstance(v, list) or len(v) != n or not all(isinstance(i, int) for i in v):
            raise bad(f"params.{k}", f"{type(v).__name__} of {len(v) if isinstance(v, list) else '?'}",
                      f"a list of {n} ints")
    if any(not 0 <= t < len(TYPES) for t in params["type"]):
        raise bad("params.type", f"values outside 0..{len(TYPES) - 1}",
                  f"type codes 0..{len(TYPES) - 1} ({', '.join(TYPES)})")
    for fld in ("mean", "var"):
        v = data[fld]
        try:
            arr = np.asarray(v, float)
        except (TypeError, ValueError):
            raise bad(fld, type(v).__name__, f"a list of {n} numbers") from None
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise bad(fld, f"shape {arr.shape}" if np.all(np.isfinite(arr)) else "non-finite values",
                      f"{n} finite numbers")
        if fld == "var" and np.any(arr <= 0):
            raise bad("var", f"min {arr.min()}", "positive variances")
    try:
        edges = {int(e["id"]): str(e["key"]) for e in data["edges"]}
        nodes = {int(x["id"]): str(x["key"]) for x in data["nodes"]}
        ports = [(int(p["node"]), int(p["edge"]), int(p["end"])) for p in data["ports"]]
    except (TypeError, KeyError, ValueError) as exc:
        raise bad("edges/nodes/ports", f"malformed ({exc})", "lists of objects with id / key and node / edge / end")
    for t, e, p, k in zip(params["type"], params["edge"], params["port"], params["knot"]):
        if t == CORNER:
            for q in (p, k):
                if not 0 <= q < len(ports):
                    raise bad("params.port/knot", q, f"a corner's port indices 0..{len(ports) - 1}")
                if ports[q][1] not in edges or ports[q][0] not in nodes:
                    raise bad("ports", ports[q], "node and edge ids listed in 'nodes' / 'edges'")
            continue
        if t in PORT_TYPES and not 0 <= p < len(ports):
            raise bad("params.port", p, f"a port index 0..{len(ports) - 1}")
        if t in PORT_TYPES and (ports[p][1] not in edges or ports[p][0] not in nodes):
            raise bad("ports", ports[p], "node and edge ids listed in 'nodes' / 'edges'")
        if t not in PORT_TYPES and e not in edges:
            raise bad("params.edge", e, "an edge id listed in 'edges'")
    return n


def apply_posterior(data: dict, prior_model: HDMapModel, where: str = "posterior") -> tuple[HDMapModel, ReuseReport]:
    """``prior_model`` with the saved posterior's values wherever they apply (module doc)."""
    _validate(data, where)
    if float(data["knot_dist"]) != prior_model.knot_dist:
        raise PosteriorFormatError(f"{where}: field 'knot_dist' is {data['knot_dist']}; expected "
                                   f"{prior_model.knot_dist} (the prior model's knot distance)")
    if int(data["epsg"]) != int(prior_model.sd.epsg):
        raise PosteriorFormatError(f"{where}: field 'epsg' is {data['epsg']}; expected {prior_model.sd.epsg} "
                                   "(the SD map's UTM zone)")
    st = structure(prior_model)
    mean, var = np.asarray(data["mean"], float), np.asarray(data["var"], float)
    p = data["params"]
    same_layout = len(mean) == prior_model.n_params and p == _layout(prior_model)
    if data["sd_key"] == st["sd_key"] and same_layout:
        rep = ReuseReport(where, True, prior_model.n_params, prior_model.n_params,
                          edges_reused=sorted(prior_model.edges), ports_reused=len(prior_model.ports),
                          ports_total=len(prior_model.ports))
        return prior_model.copy_values(mean, var), rep

    saved = _param_keys(p["type"], p["edge"], p["knot"], p["line"], p["port"],
                        {int(e["id"]): str(e["key"]) for e in data["edges"]},
                        [(int(q["node"]), int(q["edge"]), int(q["end"])) for q in data["ports"]],
                        {int(x["id"]): str(x["key"]) for x in data["nodes"]})
    index = {k: i for i, k in enumerate(saved)}
    target = _model_keys(prior_model, st)
    src = np.array([index.get(k, -1) for k in target], dtype=int)
    hit = src >= 0
    if not hit.any():
        raise PosteriorFormatError(
            f"{where}: field 'sd_key' is {data['sd_key']}; expected {st['sd_key']} or an SD map sharing edges "
            f"with it: made for another SD map (none of its {len(data['edges'])} SD edges matches one of the "
            f"{len(st['edges'])} of this map)")
    new_mean, new_var = prior_model.mean.copy(), prior_model.var.copy()
    new_mean[hit], new_var[hit] = mean[src[hit]], var[src[hit]]
    knot_hit = hit & np.isin(prior_model.ptype, KNOT_TYPES)
    edges_reused = sorted({int(e) for e in prior_model.p_edge[knot_hit]})
    port_hit = hit & (prior_model.p_port >= 0)
    rep = ReuseReport(where, False, int(hit.sum()), prior_model.n_params, edges_reused=edges_reused,
                      edges_prior=sorted(set(prior_model.edges) - set(edges_reused)),
                      ports_reused=len({int(q) for q in prior_model.p_port[port_hit]}),
                      ports_total=len(prior_model.ports))
    return prior_model.copy_values(new_mean, new_var), rep


def load_posterior(path, prior_model: HDMapModel) -> tuple[HDMapModel, ReuseReport]:
    """Read a posterior saved by ``save_posterior`` as the prior of the next traversal: the values of
    ``prior_model`` (e.g. ``MapLitePrior.model_for(sd)[0]``) replaced where the file applies."""
    data = read_json_file(path, PosteriorFormatError, "an HD map posterior JSON written by save_posterior")
    return apply_posterior(data, prior_model, str(path))
