"""Read the GROUNDED calibration directory (thesis 6.5.4, Fig. 6-4).

- ``extrinsic/{parent}_to_{child}.yaml``: ``translation: [x, y, z]`` and ``rotation: [qx, qy, qz, qw]``,
  the child frame's pose in the parent frame, i.e. ``T_parent_child`` maps child-frame points into
  the parent frame (p_parent = T @ p_child). ROS-style dict forms ({x, y, z[, w]}) are accepted too.
- ``intrinsic/camera.yaml``: ROS camera_info layout (camera_matrix, distortion_coefficients, ...).
- ``intrinsic/velodyne.xml``: the Velodyne factory calibration (db.xml); per-laser corrections are
  parsed from its ``<px>`` elements.

Validation (ARCHITECTURE.md "Errors and safety"; bounds in ``layout``): translations finite and
within ``MAX_EXTRINSIC_TRANSLATION_M``, rotations finite unit quaternions; the camera matrix
finite with positive focal lengths and last row [0, 0, 1]; every velodyne laser with a unique
integer id and numeric ``rotCorrection``/``vertCorrection`` within their angle ranges. A file
that cannot be read (a directory, not UTF-8, not YAML/XML) raises GroundedFormatError naming it.
The intrinsic files are checked when first used (``camera_matrix``, ``velodyne_lasers``), so a
broken camera file does not stop a caller who needs only the extrinsics.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import deque
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from src.data.grounded import layout
from src.data.grounded.csvio import read_text_file
from src.data.grounded.errors import GroundedFormatError


@dataclass(frozen=True)
class Extrinsic:
    """A rigid transform T_parent_child; ``rotation`` is (qx, qy, qz, qw)."""

    name: str
    parent: str
    child: str
    translation: np.ndarray
    rotation: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(self.rotation).as_matrix()
        T[:3, 3] = self.translation
        return T


def _vector(doc, key: str, names: str, path: Path) -> np.ndarray:
    value = doc.get(key)
    if isinstance(value, dict):
        try:
            value = [value[n] for n in names]
        except KeyError:
            value = None
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        arr = np.empty(0)
    if arr.shape != (len(names),) or not np.all(np.isfinite(arr)):
        raise GroundedFormatError(path, f"value {value!r}", field=key,
                                  expected=f"a list of {len(names)} finite numbers [{', '.join(names)}]")
    return arr


def _load_yaml(path: Path, expected: str, missing: str):
    text = read_text_file(path, expected, missing=missing)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise GroundedFormatError(path, f"not valid YAML ({getattr(e, 'problem', None) or e})", line=line,
                                  expected=expected) from None
    except RecursionError:  # deeply nested flow collections
        raise GroundedFormatError(path, "YAML nested too deeply", expected=expected) from None


def load_extrinsic(path: Path | str, name: str | None = None) -> Extrinsic:
    path = Path(path)
    name = name or path.stem
    doc = _load_yaml(path, "a YAML mapping with keys parent, child, translation, rotation",
                     missing="extrinsic file is missing")
    if not isinstance(doc, dict):
        raise GroundedFormatError(path, "not a mapping", expected="keys parent, child, translation, rotation")
    t = _vector(doc, "translation", "xyz", path)
    q = _vector(doc, "rotation", "xyzw", path)
    lim = layout.MAX_EXTRINSIC_TRANSLATION_M
    if np.any(np.abs(t) > lim):
        raise GroundedFormatError(path, f"translation {t.tolist()} m", field="translation",
                                  expected=f"components within {lim:g} m (sensors of one vehicle)")
    with np.errstate(over="ignore"):
        norm = float(np.linalg.norm(q))
    if not abs(norm - 1.0) <= 1e-3:
        raise GroundedFormatError(path, f"quaternion norm {norm:.6f}", field="rotation", expected="a unit quaternion [qx, qy, qz, qw]")
    default_parent, _, default_child = name.partition("_to_")
    for key, default in (("parent", default_parent), ("child", default_child)):
        value = doc.get(key, default)
        if not isinstance(value, str) or not value.strip():
            raise GroundedFormatError(path, f"value {value!r}", field=key, expected="a frame name")
    return Extrinsic(name, str(doc.get("parent", default_parent)), str(doc.get("child", default_child)), t, q / norm)


@dataclass
class Calibration:
    """Everything under ``calibration/``; missing optional files are None / absent."""

    root: Path
    extrinsics: dict[str, Extrinsic] = field(default_factory=dict)
    camera: dict | None = None
    velodyne_xml: str | None = None

    def extrinsic(self, name: str) -> Extrinsic:
        try:
            return self.extrinsics[name]
        except KeyError:
            raise GroundedFormatError(layout.extrinsic_path(self.root, name), "extrinsic file is missing",
                                      expected=f"one of {layout.EXTRINSIC_FILES}") from None

    def matrix(self, name: str) -> np.ndarray:
        return self.extrinsic(name).matrix

    def transform(self, parent: str, child: str) -> np.ndarray:
        """T_parent_child by chaining extrinsics (and their inverses), e.g. ('vehicle', 'camera')."""
        edges: dict[str, list[tuple[str, np.ndarray]]] = {}
        for e in self.extrinsics.values():
            edges.setdefault(e.parent, []).append((e.child, e.matrix))
            edges.setdefault(e.child, []).append((e.parent, np.linalg.inv(e.matrix)))
        best = {parent: np.eye(4)}
        queue = deque([parent])
        while queue:
            frame = queue.popleft()
            for nxt, T in edges.get(frame, []):
                if nxt not in best:
                    best[nxt] = best[frame] @ T
                    queue.append(nxt)
        if child not in best:
            raise KeyError(f"no chain of extrinsics from {parent!r} to {child!r}; frames: {sorted(edges)}")
        return best[child]

    # -- camera ------------------------------------------------------------------------------
    def _camera_field(self, key: str, shape) -> np.ndarray:
        path = self.root / layout.CAMERA_INTRINSIC
        if self.camera is None:
            raise GroundedFormatError(path, "camera intrinsic file is missing", expected="ROS camera_info YAML")
        value = self.camera.get(key)
        data = value.get("data") if isinstance(value, dict) else value
        n = int(np.prod(shape)) if shape != -1 else "N"
        try:
            arr = np.asarray(data, dtype=float).reshape(shape)
        except (TypeError, ValueError, OverflowError):
            arr = None
        if arr is None or (shape == -1 and arr.size == 0):
            raise GroundedFormatError(path, f"value {_short(value)}", field=key,
                                      expected=f"{{rows, cols, data}} with {n} numbers") from None
        if not np.all(np.isfinite(arr)):
            raise GroundedFormatError(path, f"value {_short(value)} has NaN/inf", field=key,
                                      expected=f"{n} finite numbers")
        return arr

    def camera_matrix(self) -> np.ndarray:
        """K (3, 3): finite, fx, fy in (0, MAX_FOCAL_PX], last row [0, 0, 1]."""
        K = self._camera_field("camera_matrix", (3, 3))
        path = self.root / layout.CAMERA_INTRINSIC
        fx, fy = K[0, 0], K[1, 1]
        if not (0 < fx <= layout.MAX_FOCAL_PX and 0 < fy <= layout.MAX_FOCAL_PX):
            raise GroundedFormatError(path, f"focal lengths fx={float(fx)!r}, fy={float(fy)!r}", field="camera_matrix",
                                      expected=f"positive focal lengths up to {layout.MAX_FOCAL_PX:g} px")
        if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0.0:
            raise GroundedFormatError(path, f"matrix rows {K.tolist()}", field="camera_matrix",
                                      expected="[[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
        lim = 10 * layout.MAX_IMAGE_SIDE_PX
        if abs(K[0, 2]) > lim or abs(K[1, 2]) > lim or abs(K[0, 1]) > layout.MAX_FOCAL_PX:
            raise GroundedFormatError(path, f"principal point ({float(K[0, 2])!r}, {float(K[1, 2])!r}) or skew {float(K[0, 1])!r}",
                                      field="camera_matrix", expected=f"cx, cy within {lim:g} px")
        return K

    def distortion(self) -> np.ndarray:
        return self._camera_field("distortion_coefficients", -1)

    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels from image_width / image_height."""
        path = self.root / layout.CAMERA_INTRINSIC
        if self.camera is None:
            raise GroundedFormatError(path, "camera intrinsic file is missing", expected="ROS camera_info YAML")
        out = []
        for key in ("image_width", "image_height"):
            v = self.camera.get(key)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 < v <= layout.MAX_IMAGE_SIDE_PX:
                raise GroundedFormatError(path, f"value {_short(v)}", field=key,
                                          expected=f"a positive integer up to {layout.MAX_IMAGE_SIDE_PX}")
            out.append(v)
        return out[0], out[1]

    # -- velodyne ----------------------------------------------------------------------------
    @cached_property
    def velodyne_lasers(self) -> list[dict[str, float]]:
        """Per-laser corrections from velodyne.xml (keys without the trailing '_', degrees/cm as stored)."""
        path = self.root / layout.VELODYNE_INTRINSIC
        if self.velodyne_xml is None:
            raise GroundedFormatError(path, "velodyne calibration file is missing", expected="Velodyne db.xml")
        try:
            tree = ET.fromstring(self.velodyne_xml)
        except ET.ParseError as e:
            raise GroundedFormatError(path, f"not valid XML ({e})", line=e.position[0],
                                      expected="Velodyne db.xml") from None
        lasers, ids = [], {}
        form = f"every <px> with numeric {', '.join(k + '_' for k in layout.VELODYNE_REQUIRED)}"
        for k, px in enumerate(tree.iter("px")):
            entry = {}
            for child in px:
                if len(child):  # nested elements (none in db.xml's px) are not corrections
                    continue
                name = child.tag.rstrip("_")
                try:
                    value = float(child.text)
                except (TypeError, ValueError):
                    raise GroundedFormatError(path, f"laser {k}: <{child.tag}> is {child.text!r}", field=name,
                                              expected="a number") from None
                lo, hi = layout.VELODYNE_BOUNDS.get(name, (-layout.VELODYNE_MAX_ABS, layout.VELODYNE_MAX_ABS))
                if not lo <= value <= hi:
                    raise GroundedFormatError(path, f"laser {k}: <{child.tag}> is {value!r}", field=name,
                                              expected=f"a finite value in [{lo:g}, {hi:g}]")
                entry[name] = value
            absent = [f for f in layout.VELODYNE_REQUIRED if f not in entry]
            if absent:
                raise GroundedFormatError(path, f"laser {k} (<px> number {k + 1}) lacks {absent}", field=absent[0],
                                          expected=form)
            lid = entry["id"]
            if lid != int(lid) or lid < 0:
                raise GroundedFormatError(path, f"laser {k}: id {lid!r}", field="id", expected="a non-negative integer")
            if lid in ids:
                raise GroundedFormatError(path, f"laser id {int(lid)} repeats (px {ids[lid] + 1} and {k + 1})",
                                          field="id", expected="unique laser ids")
            ids[lid] = k
            lasers.append(entry)
        if not lasers:
            raise GroundedFormatError(path, "no <px> laser entries", expected="Velodyne db.xml with points_/item/px")
        count = tree.find(".//points_/count")
        if count is not None and (count.text or "").strip() not in ("", str(len(lasers))):
            raise GroundedFormatError(path, f"points_/count is {count.text!r} but {len(lasers)} <px> entries follow",
                                      field="count", expected="the number of laser entries")
        return sorted(lasers, key=lambda d: d["id"])

    def laser_vertical_angles(self) -> np.ndarray:
        """Vertical angle of each laser in radians (vertCorrection), ordered by laser id."""
        return np.deg2rad([d["vertCorrection"] for d in self.velodyne_lasers])


def load_calibration(root: Path | str) -> Calibration:
    """Load ``root/calibration``; raises GroundedFormatError when the directory itself is absent."""
    root = Path(root)
    cal_dir = root / layout.CALIBRATION_DIR
    if not cal_dir.is_dir():
        raise GroundedFormatError(cal_dir, "calibration directory is missing", expected="calibration/extrinsic and calibration/intrinsic")
    extrinsics = {}
    for name in layout.EXTRINSIC_FILES:
        p = layout.extrinsic_path(root, name)
        if p.exists():
            extrinsics[name] = load_extrinsic(p, name)
    camera = None
    cam_path = root / layout.CAMERA_INTRINSIC
    if cam_path.exists():
        camera = _load_yaml(cam_path, "ROS camera_info YAML", missing="camera intrinsic file is missing")
        if not isinstance(camera, dict):
            raise GroundedFormatError(cam_path, "not a mapping", expected="ROS camera_info YAML")
    vel_path = root / layout.VELODYNE_INTRINSIC
    velodyne = read_text_file(vel_path, "Velodyne db.xml") if vel_path.exists() else None
    return Calibration(root, extrinsics, camera, velodyne)


def _short(value, limit: int = 120) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."
