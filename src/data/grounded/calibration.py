"""Read the GROUNDED calibration directory (thesis 6.5.4, Fig. 6-4).

- ``extrinsic/{parent}_to_{child}.yaml``: ``translation: [x, y, z]`` and ``rotation: [qx, qy, qz, qw]``,
  the child frame's pose in the parent frame, i.e. ``T_parent_child`` maps child-frame points into
  the parent frame (p_parent = T @ p_child). ROS-style dict forms ({x, y, z[, w]}) are accepted too.
- ``intrinsic/camera.yaml``: ROS camera_info layout (camera_matrix, distortion_coefficients, ...).
- ``intrinsic/velodyne.xml``: the Velodyne factory calibration (db.xml); per-laser corrections are
  parsed from its ``<px>`` elements.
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


def load_extrinsic(path: Path | str, name: str | None = None) -> Extrinsic:
    path = Path(path)
    name = name or path.stem
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise GroundedFormatError(path, "extrinsic file is missing", expected="calibration/extrinsic/<name>.yaml") from None
    except yaml.YAMLError as e:
        raise GroundedFormatError(path, f"not valid YAML ({e})", expected="a YAML mapping") from None
    if not isinstance(doc, dict):
        raise GroundedFormatError(path, "not a mapping", expected="keys parent, child, translation, rotation")
    t = _vector(doc, "translation", "xyz", path)
    q = _vector(doc, "rotation", "xyzw", path)
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise GroundedFormatError(path, f"quaternion norm {norm:.6f}", field="rotation", expected="a unit quaternion [qx, qy, qz, qw]")
    default_parent, _, default_child = name.partition("_to_")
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
        try:
            return np.asarray(data, dtype=float).reshape(shape)
        except (TypeError, ValueError):
            raise GroundedFormatError(path, f"value {value!r}", field=key,
                                      expected=f"{{rows, cols, data}} with {int(np.prod(shape)) if shape != -1 else 'N'} numbers") from None

    def camera_matrix(self) -> np.ndarray:
        return self._camera_field("camera_matrix", (3, 3))

    def distortion(self) -> np.ndarray:
        return self._camera_field("distortion_coefficients", -1)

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
            raise GroundedFormatError(path, f"not valid XML ({e})", expected="Velodyne db.xml") from None
        lasers = []
        for px in tree.iter("px"):
            entry = {}
            for child in px:
                try:
                    entry[child.tag.rstrip("_")] = float(child.text)
                except (TypeError, ValueError):
                    continue
            lasers.append(entry)
        if not lasers:
            raise GroundedFormatError(path, "no <px> laser entries", expected="Velodyne db.xml with points_/item/px")
        return sorted(lasers, key=lambda d: d.get("id", 0.0))

    def laser_vertical_angles(self) -> np.ndarray:
        """Vertical angle of each laser in radians (vertCorrection), ordered by laser id."""
        return np.deg2rad([d.get("vertCorrection", np.nan) for d in self.velodyne_lasers])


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
        try:
            camera = yaml.safe_load(cam_path.read_text())
        except yaml.YAMLError as e:
            raise GroundedFormatError(cam_path, f"not valid YAML ({e})", expected="ROS camera_info YAML") from None
        if not isinstance(camera, dict):
            raise GroundedFormatError(cam_path, "not a mapping", expected="ROS camera_info YAML")
    vel_path = root / layout.VELODYNE_INTRINSIC
    velodyne = vel_path.read_text() if vel_path.exists() else None
    return Calibration(root, extrinsics, camera, velodyne)
