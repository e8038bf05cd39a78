"""Leaderboard: results JSONs (from :func:`simmees.eval.evaluate.evaluate`) → one table.

One row per method (results of one method on several splits merge into its row); columns, per
split: AP and success@1 (S@1) per end effector, AP and S@1 per difficulty level of the grasped
object, and the modular system's S@1 (max-score selection) next to its oracle-selection upper
bound. Formats: Markdown, CSV, or a single static HTML page whose table sorts by clicking a header.
"""

from __future__ import annotations

import csv
import html
import io
import json
from pathlib import Path

__all__ = ["load_results", "leaderboard_table", "render"]


def load_results(paths: list[str | Path]) -> list[dict]:
    """The results dicts of ``paths`` (``ValueError`` naming a file that is not one)."""
    out = []
    for p in paths:
        try:
            r = json.loads(Path(p).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"{p}: not a readable results JSON ({exc})") from None
        if "summary" not in r or "method" not in r:
            raise ValueError(f"{p}: not a simmees results file (no 'summary'/'method')")
        out.append(r)
    return out


def _pct(x: float | None) -> str:
    return "" if x is None else f"{100 * x:.1f}"


def leaderboard_table(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """(header, rows) with percentages as strings, rows sorted by the first AP column."""
    splits = sorted({r["split"] for r in results})
    multi = len(splits) > 1
    cols: list[str] = []
    rows: dict[str, dict[str, str]] = {}
    for r in results:
        pre = f"{r['split']} " if multi else ""
        row = rows.setdefault(r["method"], {"method": r["method"]})
        s = r["summary"]
        for ee, v in s["per_end_effector"].items():
            row[f"{pre}{ee} AP"] = _pct(v["ap"])
            row[f"{pre}{ee} S@1"] = _pct(v["success_at_1"])
        for ee, levels in s["per_level"].items():
            for lv, v in levels.items():
                if v["frames"]:
                    row[f"{pre}{ee} L{lv} AP"] = _pct(v["ap"])
                    row[f"{pre}{ee} L{lv} S@1"] = _pct(v["success_at_1"])
        m = s.get("modular", {})
        if m.get("frames"):
            row[f"{pre}modular S@1"] = _pct(m["selected"]["success_at_1"])
            row[f"{pre}modular oracle S@1"] = _pct(m["oracle"]["success_at_1"])
        for k in row:
            if k != "method" and k not in cols:
                cols.append(k)

    def rank(c: str) -> tuple:
        return ("modular" in c, " L" in c, c.endswith("S@1"), c)

    cols = sorted(cols, key=rank)
    header = ["method", *cols]
    table = [[row.get(c, "") for c in header] for row in rows.values()]
    if cols:
        table.sort(key=lambda t: -float(t[1] or -1))
    return header, table


_HTML = """<!doctype html>
<html><head><meta charset="utf-8"><title>simmees leaderboard</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
th,td{{border:1px solid #ccc;padding:4px 8px;text-align:right}}th{{cursor:pointer;background:#eee}}
td:first-child,th:first-child{{text-align:left}}</style></head><body>
<h1>simmees leaderboard</h1>
<p>Re-simulation scores in % (AP = mean P@k, k = 1..50; S@1 = success@1). Click a header to
sort.</p>
<table id="lb"><thead><tr>{head}</tr></thead><tbody>
{body}
</tbody></table>
<script>
document.querySelectorAll("#lb th").forEach((th, i) => th.addEventListener("click", () => {{
  const tb = document.querySelector("#lb tbody");
  const rows = Array.from(tb.rows);
  const asc = th.dataset.asc !== "1"; th.dataset.asc = asc ? "1" : "0";
  const key = r => {{ const t = r.cells[i].textContent; const v = parseFloat(t);
    return isNaN(v) ? t : v; }};
  rows.sort((a, b) => {{ const x = key(a), y = key(b);
    return (x > y ? 1 : x < y ? -1 : 0) * (asc ? 1 : -1); }});
  rows.forEach(r => tb.appendChild(r));
}}));
</script></body></html>
"""


def render(results: list[dict], fmt: str = "md") -> str:
    """The leaderboard as ``md``, ``csv`` or ``html`` text."""
    header, rows = leaderboard_table(results)
    if fmt == "md":
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines) + "\n"
    if fmt == "csv":
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(header)
        w.writerows(rows)
        return buf.getvalue()
    if fmt == "html":
        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = "\n".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                         for r in rows)
        return _HTML.format(head=head, body=body)
    raise ValueError(f"unknown format {fmt!r}; valid: md, csv, html")
