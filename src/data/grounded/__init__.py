"""GROUNDED dataset layer (thesis ch. 6.4-6.5).

- ``layout``: paths, CSV headers, allowed values, ``RunInfo`` (the one documented place).
- ``writer.GroundedWriter``: writes the layout (the simulator uses it).
- ``reader.GroundedDataset`` / ``RunReader``: lazy, validating readers; ``csvio.Table`` tables.
- ``groundtruth``: per-LGPR-frame pose from RTK GPS (5.6.3).
- ``packer``: per-frame CSVs -> memory-mapped arrays + pose table, resumable and atomic.
- ``timesync``: Eq. 6.3 and the LGPR-to-GPS offset by velocity correlation (6.5.3).
- ``calibration``: extrinsic/intrinsic files (6.5.4).
- ``errors.GroundedFormatError``: every malformed input.
"""

from __future__ import annotations

import importlib

# Lazy exports (PEP 562): importing one submodule (e.g. layout) does not load the rest.
_EXPORTS = {
    "Calibration": "calibration", "Extrinsic": "calibration", "load_calibration": "calibration",
    "Table": "csvio", "GroundedFormatError": "errors", "ground_truth_poses": "groundtruth",
    "RunInfo": "layout", "PackedRun": "packer", "open_packed": "packer", "pack_run": "packer",
    "GroundedDataset": "reader", "RunReader": "reader", "GroundedWriter": "writer",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
