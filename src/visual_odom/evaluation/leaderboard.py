"""The results of a grade: a terminal table, ``results.csv``, ``results.json`` and a static
``index.html`` whose table sorts by any column (a click on its header) and links each run's
report and trajectory files. No server: the page is opened from disk.
"""

from __future__ import annotations

import csv
import html
import json
from collections.abc import Sequence
from pathlib import Path

from .grade import COLUMNS, RUN_FILES

TABLE_COLUMNS = (
    ("solution", "solution"),
    ("bag", "bag"),
    ("status", "status"),
    ("ate_sim3_rmse_m", "ATE Sim(3) m"),
    ("ate_se3_rmse_m", "ATE SE(3) m"),
    ("scale_ratio", "scale"),
    ("rpe_trans_pct", "RPE %"),
    ("rpe_rot_deg_per_100m", "RPE °/100m"),
    ("t_rel_pct", "t_rel %"),
    ("r_rel_deg_per_100m", "r_rel °/100m"),
    ("frames_estimated", "frames"),
    ("vo_ms_per_frame_median", "ms/frame"),
    ("wall_s", "wall s"),
)
"""What the terminal shows (key, header); the files have every column."""


def _text(value: object) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)


def format_leaderboard(rows: Sequence[dict[str, object]]) -> str:
    """The rows (in the order given) as a fixed-width table with a rank column."""
    header = ["#", *(title for _, title in TABLE_COLUMNS)]
    body = [
        [str(rank), *(_text(row.get(key)) for key, _ in TABLE_COLUMNS)] for rank, row in enumerate(rows, 1)
    ]
    status = header.index("status")
    for line in body:
        if len(line[status]) > 60:
            line[status] = line[status][:57] + "..."
    widths = [max(len(line[i]) for line in [header, *body]) for i in range(len(header))]
    text_columns = {0, 1, 2, 3}  # rank, names and status align left
    lines = []
    for line in [header, *body]:
        cells = [
            c.ljust(w) if i in text_columns else c.rjust(w)
            for i, (c, w) in enumerate(zip(line, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def write_results(out: Path, rows: Sequence[dict[str, object]], *, title: str) -> list[Path]:
    """``results.csv``, ``results.json`` and ``index.html`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path, html_path = out / "results.csv", out / "results.json", out / "index.html"
    with csv_path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(COLUMNS), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in COLUMNS})
    json_path.write_text(json.dumps([{k: row.get(k) for k in COLUMNS} for row in rows], indent=2) + "\n")
    html_path.write_text(results_html(out, rows, title=title), encoding="utf-8")
    return [csv_path, json_path, html_path]


_SCRIPT = """
document.querySelectorAll("th").forEach((th, column) => {
  th.addEventListener("click", () => {
    const body = th.closest("table").tBodies[0];
    const ascending = th.dataset.order !== "asc";
    th.closest("tr").querySelectorAll("th").forEach(h => { delete h.dataset.order; });
    th.dataset.order = ascending ? "asc" : "desc";
    const value = row => row.cells[column].dataset.value;
    const rows = Array.from(body.rows);
    rows.sort((a, b) => {
      const x = value(a), y = value(b);
      if (x === "" || y === "") return (x === "") - (y === "");   // n/a last, either way
      const nx = Number(x), ny = Number(y);
      const order = (!isNaN(nx) && !isNaN(ny)) ? nx - ny : x.localeCompare(y);
      return ascending ? order : -order;
    });
    rows.forEach(row => body.appendChild(row));
  });
});
"""

_STYLE = """
body { font-family: sans-serif; margin: 1.5em; }
table { border-collapse: collapse; font-size: 14px; }
th, td { border: 1px solid #ccc; padding: 4px 8px; }
th { background: #eee; cursor: pointer; user-select: none; position: sticky; top: 0; }
th[data-order="asc"]::after { content: " ▲"; }
th[data-order="desc"]::after { content: " ▼"; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.bad td { background: #fff3f3; }
img { height: 64px; vertical-align: middle; }
td { white-space: nowrap; }
td.status { white-space: normal; min-width: 16em; max-width: 30em; }
"""


def results_html(out: Path, rows: Sequence[dict[str, object]], *, title: str) -> str:
    """A static page: the table with every column, sortable; links to each run's files."""
    columns = [key for key in COLUMNS if key not in ("run",)]
    head = "".join(f"<th>{html.escape(key)}</th>" for key in [*columns, "files"])
    lines = []
    for row in rows:
        cells = []
        for key in columns:
            value = row.get(key)
            sort_value = "" if value is None else str(value)
            numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
            css = " class=num" if numeric else (" class=status" if key == "status" else "")
            cells.append(f'<td data-value="{html.escape(sort_value)}"{css}>{html.escape(_text(value))}</td>')
        run = str(row.get("run") or "")
        present = [name for name in RUN_FILES if (out / run / name).is_file()]
        links = " ".join(f'<a href="{html.escape(run)}/{name}">{name}</a>' for name in present)
        if "report.png" in present:
            links = (
                f'<a href="{html.escape(run)}/report.png">'
                f'<img src="{html.escape(run)}/report.png" alt="report"></a> ' + links
            )
        cells.append(f'<td data-value="{html.escape(run)}">{links}</td>')
        row_css = "" if row.get("status") == "ok" else ' class="bad"'
        lines.append(f"<tr{row_css}>{''.join(cells)}</tr>")
    return (
        "<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8>"
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>\n"
        f"<h1>{html.escape(title)}</h1>\n"
        "<p>Click a column's header to sort by it (again: the other way).</p>\n"
        f"<table id=results><thead><tr>{head}</tr></thead><tbody>\n"
        + "\n".join(lines)
        + "\n</tbody></table>\n"
        f"<script>{_SCRIPT}</script>\n</body></html>\n"
    )
