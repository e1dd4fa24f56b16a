"""The MapLite Prior (thesis 4.3.3, "HD Map Initialization"): P(Theta) = N(mu, Sigma) from the SD map alone.

Offline: fit the model to training HD maps paired with their SD maps (src.runtime.maplite2.hdmap.fit),
then, per parameter type, regress the measured values on a feature of the SD map:

    type     feature (src.runtime.maplite2.hdmap.model)                      grouped by
    rb, lb   nominal lanes between the SD line and that boundary        -
    line     nominal lateral coordinate of the line (lanes)             -
    port_d   most lanes of the node's other edges (how wide the         degree D
             crossing road is)
    port_a   none                                                       degree D
    port_r/l nominal lanes on that side of the SD line, looking out    -
    corner   SD angle between the corner's two port bearings (rad)      -   (optional, below)

Mean: least squares mu(x) = a + b x (b = 0 when x takes one value). Variance "from the squared
residuals" (thesis): ours, a regression of the squared residuals r^2 = v0 + v1 x^2 with
v0, v1 >= 0 (non-negative least squares; v1 = 0 when x takes one value), floored at
``VAR_FLOOR``, so that e.g. a boundary four lanes out may be less certain than one lane out.
Degree groups with fewer than ``MIN_GROUP`` distinct training intersections (a map fitted with
several SD seeds counts its nodes once) use the pooled (all-degree) fit. The mean line is refitted
once without gross outliers (``TRIM_SIGMA``, ours); the variance keeps every residual.

Online: ``prior.model_for(sd)`` builds the HD map model of any SD map with these means and
variances and a list of warnings: an SD edge with no lane count gets the prior's default count
(the training maps' most common one, for one-way or two-way edges), a degree never seen in
training takes the nearest seen degree's values; a port distance beyond ``PORT_MAX_FRAC`` of its
edge (two ports that would pass each other on a short edge, so the road would vanish) is clipped
to it.

Intersection corners (ours, beyond the thesis): ``corner_round``, the one constant that shapes
every corner of the model's intersections (src.runtime.maplite2.hdmap.render; 0 = the thesis's straight
chords, 1 = circular arcs), is not a parameter of Theta: ``fit_prior_from_files`` picks it from
the training fits (src.runtime.maplite2.hdmap.fit.fit_corner_round, highest fit IoU), or takes a given
value; ``model_for`` sets it on every model.
Per-corner shapes (ours, beyond the thesis): with ``corner_params=True`` the training
fits carry one fitted k per corner (src.runtime.maplite2.hdmap.fit.fit_corners) and the prior regresses
the type ``corner`` like the others, on the corner's SD angle when that lowers the mean squared
residual by at least ``CORNER_FEATURE_GAIN`` (else a constant: b = v1 = 0); ``model_for`` then
builds per-corner models (src.runtime.maplite2.hdmap.model), means clipped to [0, CORNER_K_MAX], and the
estimator moves them. A file without the type (written before it existed, or fitted with
``corner_params=False``) builds global-k models exactly as before; ``model_for(sd, corner_params=False)``
forces that too (the benchmark's numeric ``corner_round``).

File: JSON (``save`` / ``load``), ``format`` "maplite_prior", ``version`` 1, the knot distance,
the default lane counts, per type the feature, grouping and per group {mean: [a, b],
var: [v0, v1], n} (the type ``corner`` optional), ``corner_round`` (optional: a file without it, written before it existed,
reads as 0 = chords), and the fit's provenance (maps, perturbation, seeds, port fit, fit IoU per
map, the corner fit's IoU per candidate).
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

from src.maps.sd_map import SDMap
from src.runtime.maplite2.hdmap.fit import PORT_MAX_FRAC
from src.runtime.maplite2.hdmap.model import (
    CORNER_K_MAX,
    TYPES,
    HDMapModel,
    check_corner_round,
    lane_count_known,
)
from src.utils.atomic import atomic_write_text
from src.utils.errors import MapliteError
from src.utils.json_files import check_header, read_json_file

FORMAT, VERSION = "maplite_prior", 1
VAR_FLOOR = 1e-4            # ours: m^2 / rad^2; keeps every Gaussian proper
MIN_GROUP = 3               # ours: distinct training intersections a degree group needs for its own fit
TRIM_SIGMA = 3.0            # ours: residuals beyond this many robust sigmas do not move the mean
FEATURES = {"rb": "lanes_right", "lb": "lanes_left", "line": "line_coordinate", "port_d": "cross_lanes",
            "port_a": "none", "port_r": "lanes_right", "port_l": "lanes_left", "corner": "corner_angle"}
BY_DEGREE = {"port_d", "port_a"}
OPTIONAL_TYPES = {"corner"}  # ours: a prior may lack them (the model's global corner mode)
CORNER_FEATURE_GAIN = 0.1    # ours: the corner angle is used when it cuts the mean squared residual by this share


class PriorFormatError(MapliteError, ValueError):
    """A prior file that cannot be used: names the file, the field and the expected form."""


@dataclass
class Regression:
    mean: tuple[float, float]     # a, b: mu(x) = a + b x
    var: tuple[float, float]      # v0, v1: sigma^2(x) = max(v0 + v1 x^2, VAR_FLOOR)
    n: int
    pooled: bool = False          # the group had too few samples: these are the all-degree values

    def predict(self, x) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, float)
        return self.mean[0] + self.mean[1] * x, np.maximum(self.var[0] + self.var[1] * x ** 2, VAR_FLOOR)

    def to_json(self) -> dict:
        return {"mean": list(self.mean), "var": list(self.var), "n": self.n, "pooled": self.pooled}


def _line_fit(x, y, varied: bool) -> tuple[float, float]:
    if varied:
        a, b = np.linalg.lstsq(np.stack([np.ones_like(x), x], axis=1), y, rcond=None)[0]
        return float(a), float(b)
    return float(y.mean()), 0.0


def regress(x, y, trim: float | None = TRIM_SIGMA) -> Regression:
    """Mean a + b x by least squares, variance v0 + v1 x^2 from the squared residuals (module doc).

    ``trim``: the mean line is refitted once without the samples whose residual exceeds
    ``trim`` robust standard deviations (1.4826 MAD), so a few gross fit failures do not move
    it; the variance uses every sample's residual (None: plain least squares)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1 or len(x) == 0:
        raise ValueError(f"regress: x {x.shape}, y {y.shape}; expected two equal-length non-empty 1-D arrays")
    varied = np.ptp(x) > 1e-9
    a, b = _line_fit(x, y, varied)
    if trim is not None and len(x) >= 4:
        r = y - a - b * x
        scale = 1.4826 * np.median(np.abs(r - np.median(r)))
        keep = np.abs(r) <= trim * scale if scale > 0 else np.ones(len(x), bool)
        if keep.sum() >= 2 and not keep.all():
            a, b = _line_fit(x[keep], y[keep], np.ptp(x[keep]) > 1e-9)
    r2 = (y - a - b * x) ** 2
    if varied:
        (v0, v1), _ = nnls(np.stack([np.ones_like(x), x ** 2], axis=1), r2)
    else:
        v0, v1 = float(r2.mean()), 0.0
    return Regression((a, b), (float(max(v0, VAR_FLOOR)), float(v1)), len(x))


@dataclass
class TypePrior:
    feature: str
    by_degree: bool
    groups: dict[str, Regression]    # "all", or str(degree) plus "all" (pooled)

    def regression(self, degree: int) -> tuple[Regression, int | None]:
        """The group for ``degree`` and, when the degree was never seen, the degree used instead."""
        if not self.by_degree:
            return self.groups["all"], None
        if str(degree) in self.groups:
            return self.groups[str(degree)], None
        seen = sorted(int(k) for k in self.groups if k != "all")
        if not seen:
            return self.groups["all"], None
        near = min(seen, key=lambda d: (abs(d - degree), d))
        return self.groups[str(near)], near


@dataclass
class MapLitePrior:
    knot_dist: float
    types: dict[str, TypePrior]
    default_lanes: dict[str, tuple[int, int]]   # "oneway" / "twoway" -> (forward, backward)
    provenance: dict = field(default_factory=dict)
    corner_round: float = 0.0                   # intersection-corner shape (module doc); 0 = chords

    # ---- building the prior model of an SD map --------------------------------------------
    @property
    def has_corner_params(self) -> bool:
        """The prior holds the per-corner type (module doc)."""
        return "corner" in self.types

    def model_for(self, sd: SDMap, corner_params: bool | None = None) -> tuple[HDMapModel, list[str]]:
        """The MapLite Prior of ``sd``: its HD map model with prior means and variances, and warnings.
        ``corner_params``: per-corner shapes in Theta (None: when the prior holds that type)."""
        corner_params = self.has_corner_params if corner_params is None else bool(corner_params)
        if corner_params and not self.has_corner_params:
            raise PriorFormatError("model_for(corner_params=True): the prior has no 'corner' type; refit it with "
                                   "`python train.py model=maplite_prior model.fit.corner_params=true`")
        warnings: list[str] = []
        counts = {}
        for e in sd.edges:
            if not lane_count_known(e.lanes_forward, e.lanes_backward):
                key = "oneway" if e.oneway else "twoway"
                counts[e.id] = tuple(self.default_lanes[key])
                warnings.append(f"SD edge {e.id}: no lane count (lanes_forward={e.lanes_forward}, "
                                f"lanes_backward={e.lanes_backward}); using the prior's {key} default "
                                f"{counts[e.id][0]}+{counts[e.id][1]} lanes")
        model = HDMapModel(sd, self.knot_dist, counts, self.corner_round, corner_params)
        mean, var = np.zeros(model.n_params), np.ones(model.n_params)
        for name in TYPES:
            idx = model.groups[name]
            if not idx.size:
                continue
            tp = self.types[name]
            for D in np.unique(model.p_degree[idx]):
                sel = idx[model.p_degree[idx] == D]
                reg, near = tp.regression(int(D))
                if near is not None:
                    nodes = sorted({model.ports[p].node for p in model.p_port[sel]})
                    warnings.append(f"{name}: intersection degree {D} (SD nodes {nodes}) never seen in training; "
                                    f"using degree {near}")
                mean[sel], var[sel] = reg.predict(model.feature[sel])
        corners = model.groups["corner"]
        mean[corners] = np.clip(mean[corners], 0.0, CORNER_K_MAX)
        self._unfold_ports(model, mean)   # part of the prior's definition (module doc), not a fallback
        return model.copy_values(mean, var), warnings

    @staticmethod
    def _unfold_ports(model: HDMapModel, mean: np.ndarray) -> list[int]:
        """Clip each prior port distance to ``PORT_MAX_FRAC`` of its edge (the fit's own bound), so
        that two ports of one edge never pass each other and the road keeps its extent; returns
        the edges changed."""
        out = []
        for eid, ek in model.edges.items():
            idx = [model.ports[p].params[0] for p in ek.ports if p >= 0]
            cap = PORT_MAX_FRAC * model.frames[eid].length
            if idx and mean[idx].max() > cap:
                mean[idx] = np.minimum(mean[idx], cap)
                out.append(eid)
        return out

    # ---- file ------------------------------------------------------------------------------
    def to_json(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "knot_dist": self.knot_dist,
                "default_lanes": {k: list(v) for k, v in self.default_lanes.items()},
                "corner_round": self.corner_round,
                "types": {k: {"feature": t.feature, "by_degree": t.by_degree,
                              "groups": {g: r.to_json() for g, r in t.groups.items()}} for k, t in self.types.items()},
                "provenance": self.provenance}

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(self.to_json(), indent=1))   # a reader never sees half a prior
        return path

    @classmethod
    def load(cls, path) -> MapLitePrior:
        data = read_json_file(path, PriorFormatError, "a MapLite prior JSON",
                              "`python train.py model=maplite_prior` writes one")
        return cls.from_json(data, str(path))

    @classmethod
    def from_json(cls, data, where: str = "prior") -> MapLitePrior:
        def bad(fld, got, want):
            return PriorFormatError(f"{where}: field '{fld}' is {got!r}; expected {want}")

        check_header(data, where, FORMAT, VERSION, PriorFormatError)
        kd = data.get("knot_dist")
        if not isinstance(kd, (int, float)) or not kd > 0:
            raise bad("knot_dist", kd, "a positive number of metres")
        dl = data.get("default_lanes")
        if not isinstance(dl, dict):
            raise bad("default_lanes", dl, "an object {oneway: [f, 0], twoway: [f, b]}")
        default_lanes = {}
        for k in ("oneway", "twoway"):
            v = dl.get(k)
            if not (isinstance(v, list) and len(v) == 2 and all(isinstance(i, int) for i in v)
                    and lane_count_known(*v)):
                raise bad(f"default_lanes.{k}", v, "[lanes_forward >= 1, lanes_backward >= 0]")
            default_lanes[k] = (v[0], v[1])
        cr = data.get("corner_round", 0.0)
        if isinstance(cr, bool) or not isinstance(cr, (int, float)) or not np.isfinite(cr) or cr < 0:
            raise bad("corner_round", cr, "a finite number >= 0 (0 = straight corners), or no field")
        types_in = data.get("types")
        if not isinstance(types_in, dict):
            raise bad("types", types_in, f"an object with the types {list(TYPES)}")
        types = {}
        for name in TYPES:
            t = types_in.get(name)
            if t is None and name in OPTIONAL_TYPES:
                continue
            if not isinstance(t, dict):
                raise bad(f"types.{name}", t, "an object {feature, by_degree, groups}")
            groups_in = t.get("groups")
            if not isinstance(groups_in, dict) or "all" not in groups_in:
                raise bad(f"types.{name}.groups", groups_in, "an object holding at least the group 'all'")
            groups = {}
            for g, r in groups_in.items():
                fld = f"types.{name}.groups.{g}"
                if g != "all" and not g.isdigit():
                    raise bad(fld, g, "'all' or an intersection degree")
                if not isinstance(r, dict):
                    raise bad(fld, r, "an object {mean: [a, b], var: [v0, v1], n}")
                for key in ("mean", "var"):
                    v = r.get(key)
                    if not (isinstance(v, list) and len(v) == 2
                            and all(isinstance(c, (int, float)) and np.isfinite(c) for c in v)):
                        raise bad(f"{fld}.{key}", v, "a list of 2 finite numbers")
                if r["var"][0] < 0 or r["var"][1] < 0:
                    raise bad(f"{fld}.var", r["var"], "non-negative [v0, v1]")
                groups[g] = Regression(tuple(map(float, r["mean"])), tuple(map(float, r["var"])),
                                       int(r.get("n", 0)), bool(r.get("pooled", False)))
            types[name] = TypePrior(str(t.get("feature", FEATURES[name])), bool(t.get("by_degree", False)), groups)
        return cls(float(kd), types, default_lanes, dict(data.get("provenance", {})), float(cr))

    def summary(self) -> dict[str, dict[str, str]]:
        """Per type and group: 'mu = a + b x, sigma^2 = v0 + v1 x^2 (n samples)' with x the type's feature."""
        out = {}
        for name, t in self.types.items():
            out[name] = {g: (f"mu = {r.mean[0]:.3f} + {r.mean[1]:.3f} x, sigma^2 = {r.var[0]:.3f} + {r.var[1]:.3f} x^2"
                             f" (x = {t.feature}, n = {r.n}{', pooled' if r.pooled else ''})")
                         for g, r in t.groups.items()}
        return out


def _regress_corner(x, y) -> tuple[Regression, dict]:
    """The corner type: on the corner angle when that helps enough, else a constant (module doc);
    and the comparison (for the provenance)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    lin, const = regress(x, y), regress(np.zeros_like(x), y)
    mse = [float(np.mean((y - r.predict(xx)[0]) ** 2)) for r, xx in ((lin, x), (const, np.zeros_like(x)))]
    use = mse[0] <= (1.0 - CORNER_FEATURE_GAIN) * mse[1]
    info = {"mse_angle": round(mse[0], 5), "mse_constant": round(mse[1], 5), "feature": "corner_angle" if use else "none",
            "k_quartiles": [round(float(q), 3) for q in np.percentile(y, [25, 50, 75])]}
    return (lin if use else const), info


def fit_prior(fits, provenance: dict | None = None, corner_round: float = 0.0) -> MapLitePrior:
    """Regress the MapLite prior from ``fit.FitResult``s of the training maps (measured values
    only); ``corner_round``: the models' corner shape (module doc). Fits of per-corner models
    (``fit_hd_map(corners=True)``) also give the type ``corner``."""
    fits = list(fits)
    if not fits:
        raise ValueError("fit_prior: no fitted maps; expected at least one FitResult of a training map")
    kd = {f.model.knot_dist for f in fits}
    if len(kd) != 1:
        raise ValueError(f"fit_prior: fits use knot_dist {sorted(kd)}; expected one value")
    with_corners = {f.model.corner_params for f in fits}
    if len(with_corners) != 1:
        raise ValueError("fit_prior: some fits have per-corner parameters and some not; expected one kind")
    with_corners = with_corners.pop()
    types = {}
    for t, name in enumerate(TYPES):
        if name == "corner" and not with_corners:
            continue
        xs, ys, ds, nodes = [], [], [], []
        for f in fits:
            m = f.model
            sel = np.flatnonzero((m.ptype == t) & f.measured)
            xs.append(m.feature[sel])
            ys.append(m.mean[sel])
            ds.append(m.p_degree[sel])
            nodes += [(f.name, m.ports[p].node if p >= 0 else -1) for p in m.p_port[sel]]
        x, y, d = np.concatenate(xs), np.concatenate(ys), np.concatenate(ds)
        if not len(x):
            raise ValueError(f"fit_prior: no measured {name} parameter in the training fits")
        if name == "corner":
            reg, info = _regress_corner(x, y)
            groups = {"all": reg}
            provenance = {**(provenance or {}), "corner_regression": info}
        else:
            groups = {"all": regress(x, y)}
        if name in BY_DEGREE:
            for D in np.unique(d):
                sel = np.flatnonzero(d == D)
                n_nodes = len({nodes[i] for i in sel})
                r = regress(x[sel], y[sel]) if n_nodes >= MIN_GROUP else None
                groups[str(int(D))] = r or Regression(groups["all"].mean, groups["all"].var, len(sel), True)
        types[name] = TypePrior(FEATURES[name], name in BY_DEGREE, groups)
    lanes = Counter(c for f in fits for c in f.model.lane_counts.values())
    oneway = [c for c, _ in lanes.most_common() if c[1] == 0]
    twoway = [c for c, _ in lanes.most_common() if c[1] > 0]
    default = {"oneway": oneway[0] if oneway else (1, 0), "twoway": twoway[0] if twoway else (1, 1)}
    return MapLitePrior(kd.pop(), types, default, dict(provenance or {}), check_corner_round(corner_round))


def fit_prior_from_files(maps: dict[str, str], train: list[str], out: str, knot_dist: float = 5.0,
                         perturb_m: float = 8.0, correlation_length_m: float = 50.0, seeds=(0, 1, 2, 3),
                         report: dict[str, list[str]] | None = None, iou_resolution_m: float = 0.5,
                         port_fit: str = "geometric", corner_round="fit", corner_grid=None,
                         corner_params: bool = True) -> dict:
    """Fit the prior on the ``train`` maps (each SD-derived with every seed), save it to ``out``;
    fit (for information only, never regressed) the maps of ``report`` ({split: [map, ...]}) too.
    ``port_fit``: fit.fit_hd_map's ``ports``. ``corner_round``: "fit" (the value of
    ``corner_grid``, default fit.CORNER_GRID, with the best mean fit IoU over the training
    fits) or a number (0 = the thesis's straight chords). The defaults are configs/model/maplite_prior.yaml's
    ``fit`` values. Returns a summary for the caller to print."""
    from src.maps.hd_loader import load_hd_map
    from src.maps.hd_to_sd import derive_sd_map
    from src.runtime.maplite2.hdmap.fit import CORNER_GRID, fit_corner_round, fit_hd_map

    if corner_round != "fit":
        corner_round = check_corner_round(corner_round)

    others = [m for names in (report or {}).values() for m in names if m not in train]
    unknown = [m for m in list(train) + others if m not in maps]
    if unknown:
        raise ValueError(f"maps {unknown} are not in the maps table (known: {sorted(maps)})")
    t0 = time.process_time()
    ious: dict[str, list[float]] = {}
    fits, pairs = [], []
    for name in list(train) + others:
        hd = load_hd_map(maps[name])
        for seed in seeds:
            sd = derive_sd_map(hd, perturb_m, correlation_length_m, seed=int(seed))
            fit = fit_hd_map(hd, sd, knot_dist, iou_resolution_m, name=name, ports=port_fit if name in train else "geometric",
                             corners=bool(corner_params) and name in train)
            ious.setdefault(name, []).append(round(fit.iou, 4))
            if name in train:
                fits.append(fit)
                pairs.append((hd, fit))
    provenance = {"train_maps": {m: str(maps[m]) for m in train}, "perturb_m": perturb_m,
                  "correlation_length_m": correlation_length_m, "seeds": [int(s) for s in seeds],
                  "fit_iou": {m: ious[m] for m in train}, "iou_resolution_m": iou_resolution_m, "port_fit": port_fit,
                  "corner_params": bool(corner_params),
                  "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    if corner_round == "fit":
        corner_round, table = fit_corner_round(pairs, CORNER_GRID if corner_grid is None else corner_grid,
                                               iou_resolution_m)
        provenance["corner_fit_iou"] = {k: round(v, 5) for k, v in table.items()}
    provenance["corner_round"] = corner_round
    prior = fit_prior(fits, provenance, corner_round)
    path = prior.save(out)
    by_split = {"train": {m: ious[m] for m in train}}
    for split, names in (report or {}).items():
        by_split[split] = {m: ious[m] for m in names}
    return {"path": str(path), "bytes": path.stat().st_size, "fit_iou": by_split, "cpu_s": time.process_time() - t0,
            "types": prior.summary(), "default_lanes": prior.default_lanes, "corner_round": prior.corner_round,
            "corner_fit_iou": provenance.get("corner_fit_iou"), "corner_params": prior.has_corner_params,
            "corner_regression": prior.provenance.get("corner_regression")}
