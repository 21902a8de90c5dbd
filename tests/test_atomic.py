"""utils/atomic: temporary files of dead writers are swept, live ones are kept."""

from __future__ import annotations

import os
import subprocess
import sys

from sphpose_cli.utils.atomic import write_text


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_atomic_write_sweeps_dead_writers_temp_files_and_keeps_live_ones(tmp_path):
    dead = tmp_path / f".000001.{_dead_pid()}.abcd1234.png.tmp.png"
    live = tmp_path / f".000002.{os.getpid()}.efgh5678.png.tmp.png"
    other = tmp_path / ".hidden_user_file.png"
    for p in (dead, live, other):
        p.write_bytes(b"x")
    write_text(tmp_path / "table.csv", "a,b\n")
    assert (tmp_path / "table.csv").read_text() == "a,b\n"
    assert not dead.exists() and live.exists() and other.exists()
