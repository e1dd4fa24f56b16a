"""Procedural random fields evaluated on demand: the building blocks of the subsurface (thesis 5.4).

Nothing here is stored on a grid. A value at a horizontal point (x, y) (UTM metres) is computed
from integer hashes of the surrounding lattice cells, so any place of the world can be evaluated
at any time, the field never repeats (the hash takes the full 64-bit lattice index) and two
evaluations of the same place give the same value.

- ``LatticeField``: a smooth vector-valued Gaussian-like random field. Each lattice node holds a
  row of a fixed table of Gaussian vectors chosen by hashing the node index; the field between
  nodes is the uniform cubic B-spline blend of the 4x4 surrounding nodes (C2-continuous, so near
  poses give near values). The lattice is rotated and offset per field so that grid axes do not
  line up between fields or with the UTM axes. Correlation ~ exp(-0.75 d^2 / cell^2).
- ``CellPoints``: a hashed point process: every cell of a square lattice holds ``per_cell``
  points with hashed offsets and attributes; a query returns the points of the 3x3 cells
  around each query point, which includes every point closer than one cell size.

All hashing is vectorised numpy uint64 arithmetic (wrapping multiplication is intended).
"""

from __future__ import annotations

import numpy as np

_M1 = np.uint64(0x9E3779B97F4A7C15)
_M2 = np.uint64(0xC2B2AE3D27D4EB4F)
_M3 = np.uint64(0xBF58476D1CE4E5B9)
_M4 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)

#: Average over a cell of sum(w^2) of the 2-D B-spline weights, by spline order; dividing the
#: table by its square root gives the interpolated field unit variance (which varies within a
#: cell by about +-9 % for cubic and +-17 % for quadratic splines).
_BSPLINE_VAR_2D = {2: 0.3025, 3: 0.2298}
#: Correlation of a field is ~exp(-d^2 / (2 (k cell)^2)) with k = sqrt(2 var(B-spline kernel)).
CORRELATION_SCALE = {2: 0.7071, 3: 0.8165}


def _mix(h: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser: a bijective avalanche of a uint64 array (in place where possible)."""
    h = h ^ (h >> _S30)
    h *= _M3
    h ^= h >> _S27
    h *= _M4
    h ^= h >> _S31
    return h


def hash2(ix: np.ndarray, iy: np.ndarray, salt: int) -> np.ndarray:
    """Hash integer lattice coordinates (any shape, int64) to uint64 with a per-field salt."""
    with np.errstate(over="ignore"):
        h = ix.astype(np.uint64) * _M1
        h ^= iy.astype(np.uint64) * _M2
        h ^= np.uint64(salt & 0xFFFFFFFFFFFFFFFF)
        return _mix(h)


def _salt(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**63 - 1))


def bspline_weights(t: np.ndarray, order: int = 3) -> np.ndarray:
    """Uniform B-spline weights for fractional positions t in [0, 1).

    order 3 (cubic, C2): nodes -1, 0, 1, 2; order 2 (quadratic, C1): nodes 0, 1, 2 of a lattice
    shifted by half a cell (see ``LatticeField``).
    """
    t2 = t * t
    if order == 2:
        return np.stack([0.5 * (1.0 - t) ** 2, -t2 + t + 0.5, 0.5 * t2], axis=-1)
    t3 = t2 * t
    omt = 1.0 - t
    return np.stack(
        [omt * omt * omt, 3.0 * t3 - 6.0 * t2 + 4.0, -3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0, t3], axis=-1
    ) * (1.0 / 6.0)


class LatticeField:
    """Smooth random vector field R^2 -> R^dim with unit variance per component.

    Args:
        cell: lattice spacing (m); the correlation length is CORRELATION_SCALE[order] * cell.
        dim: number of independent components returned per point.
        rng: source of the table, salt, rotation and offset.
        order: 3 (cubic B-spline, 4x4 nodes, C2) or 2 (quadratic, 3x3 nodes, C1, ~half the cost).
        table_bits: log2 of the number of Gaussian rows in the lookup table.
    """

    def __init__(self, cell: float, dim: int, rng: np.random.Generator, order: int = 3, table_bits: int = 15):
        if order not in (2, 3):
            raise ValueError(f"B-spline order must be 2 or 3, got {order}")
        self.cell = float(cell)
        self.dim = int(dim)
        self.order = order
        self._shift = np.uint64(64 - table_bits)
        var = _BSPLINE_VAR_2D[order]
        self.table = (rng.standard_normal((1 << table_bits, dim)) / np.sqrt(var)).astype(np.float32)
        self.salt = _salt(rng)
        ang = rng.uniform(0.0, np.pi)
        self._c, self._s = np.cos(ang), np.sin(ang)
        self._off = rng.uniform(0.0, 1.0, size=2)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Evaluate at points x, y (same shape S) -> array of shape S + (dim,), float32."""
        shape = np.shape(x)
        x = np.ravel(np.asarray(x, dtype=np.float64))
        y = np.ravel(np.asarray(y, dtype=np.float64))
        u = (self._c * x + self._s * y) / self.cell + self._off[0]
        v = (-self._s * x + self._c * y) / self.cell + self._off[1]
        first = -1 if self.order == 3 else 0
        if self.order == 2:
            u -= 0.5
            v -= 0.5
        iu = np.floor(u)
        iv = np.floor(v)
        wu = bspline_weights((u - iu).astype(np.float32), self.order)
        wv = bspline_weights((v - iv).astype(np.float32), self.order)
        iu = iu.astype(np.int64)
        iv = iv.astype(np.int64)
        n = self.order + 1
        with np.errstate(over="ignore"):
            hu = [(iu + (d + first)).astype(np.uint64) * _M1 for d in range(n)]
            hv = [((iv + (d + first)).astype(np.uint64) * _M2) ^ np.uint64(self.salt) for d in range(n)]
            out = np.zeros((x.size, self.dim), dtype=np.float32)
            for a in range(n):
                for b in range(n):
                    idx = _mix(hu[a] ^ hv[b]) >> self._shift
                    out += (wu[:, a] * wv[:, b])[:, None] * self.table[idx.astype(np.intp)]
        return out.reshape(shape + (self.dim,))


class CellPoints:
    """Hashed point process: ``per_cell`` points per square cell with ``n_attr`` attributes.

    Attributes start uniform in [0, 1); owners may transform ``attr_table`` in place (e.g. to
    depths and strengths). ``near(x, y, radius)`` returns the points within ``radius`` (<= cell)
    of each query point, found among the 3x3 cells around it, so responses tapered to zero
    within ``radius`` are continuous in the query position. ``cells(x, y)`` returns every point
    of the 3x3 cells, dense.
    """

    def __init__(self, cell: float, per_cell: int, n_attr: int, rng: np.random.Generator, table_bits: int = 14):
        self.cell = float(cell)
        self.per_cell = int(per_cell)
        self.n_attr = int(n_attr)
        self._shift = np.uint64(64 - table_bits)
        self.uv_table = rng.uniform(0.0, 1.0, size=(1 << table_bits, per_cell, 2))
        self.attr_table = rng.uniform(0.0, 1.0, size=(1 << table_bits, per_cell, n_attr))
        self.salt = _salt(rng)

    _DU = np.array([-1, 0, 1, -1, 0, 1, -1, 0, 1], dtype=np.int64)
    _DV = np.array([-1, -1, -1, 0, 0, 0, 1, 1, 1], dtype=np.int64)

    def _offsets(self, x: np.ndarray, y: np.ndarray):
        """Table rows (P, 9) and point-minus-query offsets dx, dy (P, 9 * per_cell)."""
        cu = np.floor(x / self.cell).astype(np.int64)[:, None] + self._DU[None, :]
        cv = np.floor(y / self.cell).astype(np.int64)[:, None] + self._DV[None, :]
        idx = (hash2(cu, cv, self.salt) >> self._shift).astype(np.intp)
        uv = self.uv_table[idx]  # (P, 9, per_cell, 2)
        n = 9 * self.per_cell
        dx = ((cu[:, :, None] + uv[..., 0]) * self.cell - x[:, None, None]).reshape(x.size, n)
        dy = ((cv[:, :, None] + uv[..., 1]) * self.cell - y[:, None, None]).reshape(x.size, n)
        return idx, dx, dy

    def cells(self, x: np.ndarray, y: np.ndarray):
        """All points of the 3x3 cells: dx, dy (P, 9 * per_cell) and attr (P, 9 * per_cell, n_attr)."""
        x = np.ravel(np.asarray(x, dtype=np.float64))
        y = np.ravel(np.asarray(y, dtype=np.float64))
        idx, dx, dy = self._offsets(x, y)
        return dx, dy, self.attr_table[idx].reshape(x.size, -1, self.n_attr)

    def near(self, x: np.ndarray, y: np.ndarray, radius: float):
        """Points within ``radius`` of the queries: (query index, squared distance h2, attr (K, n_attr))."""
        if radius > self.cell:
            raise ValueError(f"radius {radius} exceeds the cell size {self.cell}: points would be missed")
        x = np.ravel(np.asarray(x, dtype=np.float64))
        y = np.ravel(np.asarray(y, dtype=np.float64))
        idx, dx, dy = self._offsets(x, y)
        h2 = (dx * dx + dy * dy).ravel()
        sel = np.flatnonzero(h2 < radius * radius)
        query = sel // (9 * self.per_cell)
        k = sel % (9 * self.per_cell)
        rows = idx[query, k // self.per_cell]
        return query, h2[sel], self.attr_table[rows, k % self.per_cell]
