"""Every writer of a file another part reads survives SIGKILL (ARCHITECTURE.md "Errors and safety").

Each writer rewrites a large output in a child process that is SIGKILLed at several moments; the
final path is then absent or a complete version, read in full by its reader, never truncated
(``tests.faults.cases_writers.kill_writer``). A GROUNDED ``overwrite=True`` killed at each step of
its two renames leaves a run that the next open restores: the old version until the new one is
in place, the new one after. These tests start subprocesses, hence ``slow`` (ARCHITECTURE.md
"Tests and experiments").
"""

from __future__ import annotations

import pytest

from tests.faults.cases_writers import PUBLISH_POINTS, WRITERS, kill_writer

pytestmark = pytest.mark.slow

DELAYS_S = (0.05, 0.4)


@pytest.mark.parametrize("delay_s", DELAYS_S)
@pytest.mark.parametrize("name", sorted(WRITERS))
def test_killed_writer_leaves_old_or_whole_file(name, delay_s, tmp_path):
    state, version = kill_writer(name, tmp_path, delay_s)
    assert state in ("absent", "whole")
    if state == "whole":
        assert version is not None and version >= 0
    leftovers = [p for p in tmp_path.rglob("*") if p.is_file() and p.name.endswith(".tmp") and p.stat().st_size]
    # a kill mid-write leaves at most hidden temporary files, which no reader opens
    assert all(p.name.startswith(".") for p in leftovers), [str(p) for p in leftovers]


@pytest.mark.parametrize("point", PUBLISH_POINTS)
def test_overwrite_killed_at_each_rename_is_recovered(point, tmp_path):
    state, version = kill_writer("grounded_run", tmp_path, 0, hook=point)
    assert state == "whole", f"run missing after a kill at {point}"
    assert version == (0 if point in ("before_first", "between") else 1)


def test_pack_after_overwrite_killed_between_renames(tmp_path):
    """pack_run (not only the writer) restores the run before it reads it."""
    from src.data.grounded.packer import pack_run
    from tests.faults.cases_writers import N_RUN

    runs = tmp_path / "ds" / "runs"
    kill_writer("grounded_run", tmp_path, 0, hook="between", read_back=False)
    assert not (runs / "run_0001").exists() and any(".old-" in p.name for p in runs.iterdir())
    packed = pack_run(tmp_path / "ds", 1, tmp_path / "pack")
    assert len(packed) == N_RUN and (runs / "run_0001").is_dir()
    assert not [p.name for p in runs.iterdir() if p.name.startswith(".")]
