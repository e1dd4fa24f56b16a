"""Fault cases of the GROUNDED calibration reader (thesis 6.5.4): the extrinsic YAMLs, the camera
intrinsic YAML (ROS camera_info) and velodyne.xml (db.xml).

Each case copies the dataset of ``cases_grounded_runs.pristine_root``, damages one calibration
file and loads it with ``load_calibration`` (the intrinsics through the accessor that uses them).
Bounds: ``src.data.grounded.layout`` (MAX_EXTRINSIC_TRANSLATION_M, MAX_FOCAL_PX, VELODYNE_*).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from src.data.grounded import layout
from src.data.grounded.calibration import load_calibration
from tests.faults.cases_grounded_runs import dataset_copy, insert_bytes, replace_with_directory
from tests.faults.fuzz import fuzz_cases
from tests.faults.harness import Case

EXTRINSIC = "vehicle_to_velodyne"
EXT_DOC = "parent: vehicle\nchild: velodyne\ntranslation: {t}\nrotation: {q}\n"
CAMERA_DOC = ("image_width: {w}\nimage_height: 6\ndistortion_model: plumb_bob\n"
              "camera_matrix: {{rows: 3, cols: 3, data: {k}}}\n"
              "distortion_coefficients: {{rows: 1, cols: 5, data: {d}}}\n")
K_OK = "[5.0, 0, 4, 0, 5, 3, 0, 0, 1]"
D_OK = "[0.1, 0, 0, 0, 0]"
PX = "<item><px><id_>{id}</id_><rotCorrection_>{rot}</rotCorrection_>{vert}</px></item>"


def _path(root: Path, which: str) -> Path:
    if which == "extrinsic":
        return layout.extrinsic_path(root, EXTRINSIC)
    return root / (layout.CAMERA_INTRINSIC if which == "camera" else layout.VELODYNE_INTRINSIC)


def _call(which: str):
    if which == "extrinsic":
        return lambda cal: cal.extrinsic(EXTRINSIC).matrix
    if which == "camera":
        return lambda cal: cal.camera_matrix()
    return lambda cal: cal.laser_vertical_angles()


def _case(component, which, name, damage, mentions, finding="", call=None):
    def run(tmp: Path):
        root = dataset_copy(tmp)
        p = _path(root, which)
        damage(p) if callable(damage) else p.write_bytes(damage.encode() if isinstance(damage, str) else damage)
        return (call or _call(which))(load_calibration(root))
    return Case(component, name, run, mentions=mentions, finding=finding)


def _velodyne(lasers, count=None) -> str:
    items = "".join(PX.format(id=i, rot=r, vert="" if v is None else f"<vertCorrection_>{v}</vertCorrection_>")
                    for i, r, v in lasers)
    n = len(lasers) if count is None else count
    return (f'<?xml version="1.0"?>\n<boost_serialization><DB><points_><count>{n}</count>{items}'
            "</points_></DB></boost_serialization>\n")


def cases() -> list[Case]:
    ext, cam, vel = "grounded_extrinsic", "grounded_camera_intrinsic", "grounded_velodyne_xml"
    f = f"{EXTRINSIC}.yaml"
    q_ok = "[0, 0, 0, 1]"
    out = [
        _case(ext, "extrinsic", "translation_1e300", EXT_DOC.format(t="[1e300, 0, 1.9]", q=q_ok), (f, "translation"),
              "1e300 in extrinsics"),
        _case(ext, "extrinsic", "translation_1000_m", EXT_DOC.format(t="[1000.0, 0, 1.9]", q=q_ok), (f, "translation")),
        _case(ext, "extrinsic", "translation_nan", EXT_DOC.format(t="[.nan, 0, 1.9]", q=q_ok), (f, "translation")),
        _case(ext, "extrinsic", "translation_two_values", EXT_DOC.format(t="[1.0, 0]", q=q_ok), (f, "translation")),
        _case(ext, "extrinsic", "rotation_nan", EXT_DOC.format(t="[1, 0, 1.9]", q="[.nan, 0, 0, 1]"), (f, "rotation")),
        _case(ext, "extrinsic", "rotation_1e300", EXT_DOC.format(t="[1, 0, 1.9]", q="[1e300, 0, 0, 1]"), (f, "rotation"),
              "1e300 in extrinsics"),
        _case(ext, "extrinsic", "rotation_not_unit", EXT_DOC.format(t="[1, 0, 1.9]", q="[0, 0, 0, 2]"), (f, "rotation")),
        _case(ext, "extrinsic", "rotation_text", EXT_DOC.format(t="[1, 0, 1.9]", q="identity"), (f, "rotation")),
        _case(ext, "extrinsic", "invalid_yaml", "translation: [1, 0\nrotation: {", (f, "YAML")),
        _case(ext, "extrinsic", "not_a_mapping", "- 1\n- 2\n", (f, "mapping")),
        _case(ext, "extrinsic", "parent_not_a_name", "parent: [1, 2]\n" + EXT_DOC.format(t="[1, 0, 1.9]", q=q_ok)[16:],
              (f, "parent")),
        _case(ext, "extrinsic", "non_utf8_bytes", lambda p: insert_bytes(p, 10), (f, "UTF-8"),
              "non-UTF8 bytes in the extrinsic YAML"),
        _case(ext, "extrinsic", "directory_in_place", replace_with_directory, (f, "directory"),
              "a directory in place of the extrinsic YAML"),
        _case(ext, "extrinsic", "empty_file", b"", (f, "mapping")),
        _case(cam, "camera", "nan_camera_matrix", CAMERA_DOC.format(w=8, k="[.nan, 0, 4, 0, 5, 3, 0, 0, 1]", d=D_OK),
              ("camera.yaml", "camera_matrix"), "a NaN camera matrix"),
        _case(cam, "camera", "negative_focal", CAMERA_DOC.format(w=8, k="[-5.0, 0, 4, 0, 5, 3, 0, 0, 1]", d=D_OK),
              ("camera.yaml", "camera_matrix")),
        _case(cam, "camera", "zero_focal", CAMERA_DOC.format(w=8, k="[5.0, 0, 4, 0, 0, 3, 0, 0, 1]", d=D_OK),
              ("camera.yaml", "camera_matrix")),
        _case(cam, "camera", "eight_numbers", CAMERA_DOC.format(w=8, k="[5.0, 0, 4, 0, 5, 3, 0, 0]", d=D_OK),
              ("camera.yaml", "camera_matrix")),
        _case(cam, "camera", "bad_last_row", CAMERA_DOC.format(w=8, k="[5.0, 0, 4, 0, 5, 3, 0, 1, 1]", d=D_OK),
              ("camera.yaml", "camera_matrix")),
        _case(cam, "camera", "focal_1e300", CAMERA_DOC.format(w=8, k="[1e300, 0, 4, 0, 5, 3, 0, 0, 1]", d=D_OK),
              ("camera.yaml", "camera_matrix")),
        _case(cam, "camera", "distortion_nan", CAMERA_DOC.format(w=8, k=K_OK, d="[.nan, 0, 0, 0, 0]"),
              ("camera.yaml", "distortion_coefficients"), call=lambda cal: cal.distortion()),
        _case(cam, "camera", "image_width_negative", CAMERA_DOC.format(w=-8, k=K_OK, d=D_OK),
              ("camera.yaml", "image_width"), call=lambda cal: cal.image_size()),
        _case(cam, "camera", "non_utf8_bytes", lambda p: insert_bytes(p, 5), ("camera.yaml", "UTF-8")),
        _case(cam, "camera", "invalid_yaml", "camera_matrix: {rows: 3, data: [1, 2\n", ("camera.yaml", "YAML")),
        _case(vel, "velodyne", "missing_vertCorrection", _velodyne([(0, 2.5, -2.0), (1, -1.5, None)]),
              ("velodyne.xml", "vertCorrection"), "a missing vertCorrection"),
        _case(vel, "velodyne", "vertCorrection_text", _velodyne([(0, 2.5, "abc"), (1, -1.5, -7.0)]),
              ("velodyne.xml", "vertCorrection")),
        _case(vel, "velodyne", "vertCorrection_1e300", _velodyne([(0, 2.5, "1e300"), (1, -1.5, -7.0)]),
              ("velodyne.xml", "vertCorrection")),
        _case(vel, "velodyne", "vertCorrection_nan", _velodyne([(0, 2.5, "nan"), (1, -1.5, -7.0)]),
              ("velodyne.xml", "vertCorrection")),
        _case(vel, "velodyne", "duplicate_laser_id", _velodyne([(0, 2.5, -2.0), (0, -1.5, -7.0)]), ("velodyne.xml", "id")),
        _case(vel, "velodyne", "count_mismatch", _velodyne([(0, 2.5, -2.0), (1, -1.5, -7.0)], count=64),
              ("velodyne.xml", "count")),
        _case(vel, "velodyne", "no_lasers", _velodyne([]), ("velodyne.xml", "px")),
        _case(vel, "velodyne", "not_xml", "<boost_serialization><DB>", ("velodyne.xml", "XML")),
        _case(vel, "velodyne", "non_utf8_bytes", lambda p: insert_bytes(p, 30), ("velodyne.xml", "UTF-8"),
              "non-UTF8 bytes in velodyne.xml"),
        _case(vel, "velodyne", "directory_in_place", replace_with_directory, ("velodyne.xml", "directory"),
              "a directory in place of velodyne.xml"),
    ]
    for name, (component, build, read, check) in FUZZ_TARGETS.items():
        out += fuzz_cases(component, f"fuzz_{name}", build, read, check, seed=2150 + len(name), n_flips=4, n_truncations=2)
    return out


# ---- fuzz targets ------------------------------------------------------------------------------
def _root_of(path: Path) -> Path:
    return next(p for p in path.parents if p.name == layout.CALIBRATION_DIR).parent


def _build(which):
    return lambda tmp: _path(dataset_copy(tmp), which)


def _read_extrinsic(path: Path):
    e = load_calibration(_root_of(path)).extrinsic(EXTRINSIC)
    return e.matrix


def _check_matrix(result, reference) -> None:
    R = result[:3, :3]
    assert np.isfinite(result).all(), "non-finite transform"
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-6), "rotation not orthonormal"
    assert np.abs(result[:3, 3]).max() <= layout.MAX_EXTRINSIC_TRANSLATION_M


def _read_camera(path: Path):
    return load_calibration(_root_of(path)).camera_matrix()


def _check_camera(result, reference) -> None:
    assert np.isfinite(result).all() and result[0, 0] > 0 and result[1, 1] > 0


def _read_velodyne(path: Path):
    return load_calibration(_root_of(path)).laser_vertical_angles()


def _check_velodyne(result, reference) -> None:
    assert result.shape == reference.shape, f"{result.shape} lasers != {reference.shape}"
    assert np.isfinite(result).all() and np.abs(result).max() <= np.pi / 2


FUZZ_TARGETS = {
    "extrinsic_yaml": ("grounded_extrinsic", _build("extrinsic"), _read_extrinsic, _check_matrix),
    "camera_yaml": ("grounded_camera_intrinsic", _build("camera"), _read_camera, _check_camera),
    "velodyne_xml": ("grounded_velodyne_xml", _build("velodyne"), _read_velodyne, _check_velodyne),
}
