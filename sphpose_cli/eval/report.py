"""Markdown and LaTeX tables in the paper's layout, with the papers' reported numbers beside ours.

The reported numbers live in ``sphpose_cli/resources/reported.json`` (which cites the tables). A
dataset's objects are matched to them by name (case-insensitive, with aliases such as LINEMOD's
``cam`` = ``camera``); reported columns appear when at least one object matches, labelled
"(reported)". A reported ``Average`` is shown only when every object of the paper's table is
present (it is beside ``ALL`` on YCB-Video, where it is the pooled value, and beside ``MEAN`` on
LINEMOD, where it is the mean of objects).
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from pathlib import Path
from typing import Sequence

from sphpose_cli.eval.tables import ObjectSpec

#: Which of our columns each layout shows, per block: (title, our column, reported metric key).
BLOCKS = {
    "ycb": [("ADD-S AUC (%)", "auc_adds", "auc_adds"), ("ADD(-S) AUC (%)", "auc_add_or_s", "auc_add_or_s")],
    "linemod": [("ADD(-S) accuracy, distance < 0.1 × diameter (%)", "acc_add_or_s_01d", "acc_add_or_s_01d")],
}
DETAIL = {
    "ycb": [("instances", "instances"), ("ADD-S AUC", "auc_adds"), ("ADD AUC", "auc_add"),
            ("ADD(-S) AUC", "auc_add_or_s"), ("ADD-S < 2 cm", "acc_adds_2cm")],
    "linemod": [("instances", "instances"), ("ADD < 0.1d", "acc_add_01d"), ("ADD-S < 0.1d", "acc_adds_01d"),
                ("ADD(-S) < 0.1d", "acc_add_or_s_01d")],
}
REPORTED_FOR_TABLE = {"ycb": "ycbv", "linemod": "linemod"}


@lru_cache(maxsize=1)
def load_reported() -> dict:
    """The packaged ``reported.json``."""
    path = Path(__file__).resolve().parents[1] / "resources" / "reported.json"
    return json.loads(path.read_text(encoding="utf-8"))


def _norm(name: str) -> str:
    return name.strip().lower().replace(" ", "_")


def match_reported(table: str, objects: Sequence[ObjectSpec]) -> tuple[dict | None, dict[int, str]]:
    """(reported dataset entry or None, {obj_id: reported object name}) for our objects."""
    key = REPORTED_FOR_TABLE.get(table)
    entry = load_reported()["datasets"].get(key) if key else None
    if entry is None:
        return None, {}
    names = {_norm(n): n for n in entry["objects"]}
    aliases = {_norm(a): b for a, b in entry.get("aliases", {}).items()}
    found = {}
    for o in objects:
        n = _norm(o.name)
        if n in names:
            found[o.obj_id] = names[n]
        elif n in aliases:
            found[o.obj_id] = aliases[n]
    return (entry, found) if found else (None, {})


def _num(v, digits: int = 1) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, (int,)) and not isinstance(v, bool):
        return str(v)
    return f"{v:.{digits}f}"


def _grid(table: str, rows: list[dict], objects: Sequence[ObjectSpec], col: str, metric: str,
          label: str) -> tuple[list[str], list[list[str]]]:
    """Header and body cells of one block: object | reported methods... | ours."""
    entry, match = match_reported(table, objects)
    methods = entry["columns"] if entry else []
    rep = entry["metrics"][metric]["methods"] if entry else {}
    complete = bool(entry) and set(match.values()) >= set(entry["objects"])
    header = ["object"] + [f"{m} (reported)" for m in methods] + [label]
    body = []
    by_id = {o.obj_id: o for o in objects}
    for r in rows:
        if r["object"] in ("ALL", "MEAN"):
            name = "ALL (pooled)" if r["object"] == "ALL" else "MEAN (of objects)"
            show = complete and entry.get("average_row") == r["object"]
            cells = [_num(rep[m]["average"]) if show else "–" for m in methods]
        else:
            o = by_id[r["obj_id"]]
            name = o.name + ("*" if o.symmetric else "")
            ref = match.get(o.obj_id)
            cells = [_num(rep[m]["per_object"].get(ref)) if ref else "–" for m in methods]
        body.append([name] + cells + [_num(r[col])])
    return header, body


def markdown(table: str, rows: list[dict], objects: Sequence[ObjectSpec], label: str, title: str) -> str:
    """The Markdown report: one block per metric (paper layout), then every metric of this run."""
    entry, match = match_reported(table, objects)
    out = [f"# {title}", ""]
    if entry:
        out += [f"Reported columns: {entry['source']} {len(match)}/{len(entry['objects'])} objects matched by "
                "name. They are the papers' numbers, not computed here.", ""]
    out += ["`*` = symmetric (ADD-S used for ADD(-S)). ALL pools every instance into one curve; "
            "MEAN averages the per-object values.", ""]
    for head, col, metric in BLOCKS[table]:
        header, body = _grid(table, rows, objects, col, metric, label)
        out += [f"## {head}", "", md_table(header, body), ""]
    header = ["object"] + [h for h, _ in DETAIL[table]]
    body = [[r["object"] + ("*" if r["symmetric"] is True else "")] +
            [_num(r[c], 2) for _, c in DETAIL[table]] for r in rows]
    out += [f"## All metrics of {label}", "", md_table(header, body), ""]
    return "\n".join(out)


def md_table(header: list[str], body: list[list[str]]) -> str:
    """A Markdown table: ``header`` cells, then one row per ``body`` entry; columns after the
    first right-aligned (they hold numbers). The one Markdown-table writer of the package."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines)


def _tex(s: str) -> str:
    return (s.replace("\\", "\\textbackslash{}").replace("_", "\\_").replace("&", "\\&").replace("%", "\\%")
            .replace("#", "\\#").replace("–", "-").replace("×", "$\\times$"))


def latex(table: str, rows: list[dict], objects: Sequence[ObjectSpec], label: str, caption: str) -> str:
    """A LaTeX ``tabular`` in the paper's layout: stacked metric blocks, objects as rows."""
    blocks = [_grid(table, rows, objects, col, metric, label) for _, col, metric in BLOCKS[table]]
    ncol = len(blocks[0][0])
    out = ["\\begin{table}[t]", "\\centering", "\\footnotesize",
           "\\begin{tabular}{l|" + "|".join("c" * (ncol - 1)) + "}", "\\hline"]
    for (head, _, _), (header, body) in zip(BLOCKS[table], blocks):
        out.append(f"\\multicolumn{{{ncol}}}{{c}}{{{_tex(head)}}} \\\\ \\hline")
        out.append(" & ".join(_tex(h) for h in header) + " \\\\ \\hline\\hline")
        for r in body:
            if r[0].startswith("ALL"):
                out.append("\\hline")
            out.append(" & ".join(_tex(c) for c in r) + " \\\\ \\hline")
        out.append("\\hline")
    out += ["\\end{tabular}", f"\\caption{{{_tex(caption)}}}", "\\end{table}", ""]
    return "\n".join(out)
