"""Shared helpers for benchmarks: machine description and result writing."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "bench"


def machine() -> dict:
    """Cores, Python and torch versions of this run (torch only if already imported)."""
    info = {"cores": os.cpu_count(), "python": platform.python_version(),
            "machine": platform.machine(), "date": time.strftime("%Y-%m-%d")}
    if "torch" in sys.modules:
        import torch

        info["torch"] = torch.__version__
        info["threads"] = torch.get_num_threads()
    return info


def write_result(name: str, command: str, rows: list[dict], notes: str = "") -> None:
    """Write results/bench/<name>.json and .md (a Markdown table of ``rows``)."""
    sys.path.insert(0, str(ROOT))
    from sphpose_cli.utils.atomic import write_json, write_text

    OUT.mkdir(parents=True, exist_ok=True)
    payload = {"name": name, "command": command, "machine": machine(), "rows": rows, "notes": notes}
    write_json(OUT / f"{name}.json", payload)
    cols = list(rows[0].keys()) if rows else []
    lines = [f"# {name}", "", f"Command: `{command}`", "", f"Machine: {payload['machine']}", ""]
    if cols:
        lines.append("| " + " | ".join(cols) + " |")
        lines.append("|" + "---|" * len(cols))
        for r in rows:
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    if notes:
        lines += ["", notes]
    write_text(OUT / f"{name}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
