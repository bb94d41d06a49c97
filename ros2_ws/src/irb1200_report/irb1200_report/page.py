"""The report's page: report.md and report.html with the metrics tables and the figures.

Both files sit next to the figures and link them by file name, so the directory can be moved
or zipped as a whole; the HTML needs nothing else (inline style, no scripts, no web fonts).
No ROS here.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path

from irb1200_description.load import LOAD_KEYS

from .figures import caption
from .metrics import payload_estimate

TITLE = "IRB 1200 mission report"
JOINT_COLUMNS = (1, 2, 3)  # joints whose tracking error the segment table lists


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    align: list[str]  # "l" or "r" per column


def _num(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}f}"


def mission_table(metrics: dict, source: str | None) -> Table:
    m = metrics.get("mission", {})
    rows = [["state", str(m.get("state", "unknown"))]]
    if "sim_time_s" in m:
        rows.append(["sim time", f"{_num(m['sim_time_s'])} s"])
    if "wall_time_s" in m:
        rows.append(["wall time", f"{_num(m['wall_time_s'])} s"])
    if "real_time_factor" in m:
        rows.append(["real-time factor (sim / wall)", _num(m["real_time_factor"])])
    if source:
        rows.append(["bag", source])
    return Table(["", "value"], rows, ["l", "l"])


def segment_table(metrics: dict) -> Table:
    j = JOINT_COLUMNS
    header = ["segment", "law", "start (s)", "duration (s)", "samples"]
    header += [f"RMS θ{i} (deg)" for i in j] + [f"max θ{i} (deg)" for i in j]
    rows = []
    for seg in metrics.get("segments", []):
        tr = seg.get("tracking", {})
        rms, mx = tr.get("rms_deg"), tr.get("max_deg")
        row = [seg.get("label", ""), seg.get("law", ""), _num(seg.get("start_s")), _num(seg.get("duration_s")),
               str(tr.get("samples", 0))]
        row += [_num(rms[i - 1], 4) if rms else "–" for i in j] + [_num(mx[i - 1], 4) if mx else "–" for i in j]
        rows.append(row)
    return Table(header, rows, ["l", "l"] + ["r"] * (len(header) - 2))


def grip_table(metrics: dict) -> Table | None:
    g = metrics.get("grip")
    if not g:
        return None
    rows = [
        ["gripper closed at", f"tick {g.get('tick')}"],
        ["tool position error vs g_pick", f"{_num(g.get('position_error_mm'), 4)} mm"],
        ["tool orientation error vs g_pick", f"{_num(g.get('angle_error_deg'), 4)} deg"],
    ]
    return Table(["", "value"], rows, ["l", "l"])


def payload_table(statuses: list[dict]) -> Table | None:
    est = payload_estimate(statuses)
    if est is None:
        return None
    m, s = est
    rows = [
        ["estimated mass ± standard error", f"{_num(m, 4)} ± {_num(s, 4)} kg"],
        ["± 2σ interval (≈ 95 %)", f"{_num(m - 2 * s, 4)} … {_num(m + 2 * s, 4)} kg"],
    ]
    return Table(["", "value"], rows, ["l", "l"])


def load_table(metrics: dict) -> Table | None:
    """Identified load data with standard errors, beside the truth (when the mission gave it)."""
    load = metrics.get("load")
    if not load:
        return None
    found, truth = load["identified"], load.get("truth") or {}
    units = {"mass": ("kg", 1.0), "com": ("mm", 1000.0), "i": ("g m²", 1000.0)}
    rows = []
    for key in LOAD_KEYS:
        unit, scale = units["mass" if key == "mass" else key[:3] if key.startswith("com") else "i"]
        true_value = f"{_num(truth[key] * scale, 4)}" if key in truth else "not recorded"
        rows.append([key, f"{_num(found[key] * scale, 4)} ± {_num(found.get(key + '_std', math.nan) * scale, 4)}",
                     true_value, unit])
    return Table(["parameter", "identified ± standard error", "truth", "unit"], rows, ["l", "r", "r", "l"])


def clearance_table(metrics: dict) -> Table | None:
    c = metrics.get("clearance")
    if not c:
        return None
    rows = [[task, _num(v["clearance_mm"], 1), v["closest"]] for task, v in c.items()]
    return Table(["task", "clearance (mm)", "closest pair"], rows, ["l", "r", "l"])


def other_tables(metrics: dict) -> list[tuple[str, Table]]:
    """Any other section of metrics.json that is a flat mapping (e.g. a task's own figures)."""
    out = []
    for key, value in metrics.items():
        if key in KNOWN_SECTIONS or not isinstance(value, dict):
            continue
        rows = [[_key(str(k)), _scalar(v)] for k, v in value.items() if not isinstance(v, dict | list)]
        if rows:
            out.append((key.replace("_", " ").capitalize(), Table(["", "value"], rows, ["l", "r"])))
    return out


UNITS = {"s": "s", "n": "N", "nm": "N m", "deg": "deg", "rad": "rad", "mm": "mm", "m": "m", "kg": "kg"}


def _key(key: str) -> str:
    """metrics.json key as a row name: "force_rms_error_n" -> "force rms error (N)"."""
    words = key.split("_")
    if len(words) > 1 and words[-1] in UNITS:
        return " ".join(words[:-1]) + f" ({UNITS[words[-1]]})"
    return " ".join(words)


def _scalar(v) -> str:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return str(v).lower() if isinstance(v, bool) else str(v)
    return f"{v:g}" if isinstance(v, float) else str(v)


KNOWN_SECTIONS = ("segments", "grip", "mission", "clearance")


def tables(run, metrics: dict, source: str | None) -> list[tuple[str, Table]]:
    out = [("Mission", mission_table(metrics, source))]
    out.append(("Joint tracking per segment (actual − reference, joints 1–3)", segment_table(metrics)))
    for title, table in (
        ("Grip", grip_table(metrics)),
        ("Payload estimate", payload_table(run.statuses)),
        ("Load data (tool0; inertia about the COM)", load_table(metrics)),
        ("Clearance outside the planned contacts (every recorded tick)", clearance_table(metrics)),
    ):
        if table is not None:
            out.append((title, table))
    return out + other_tables(metrics)


# -- markdown ------------------------------------------------------------------------------
def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(t: Table) -> str:
    lines = ["| " + " | ".join(_md_cell(h) or " " for h in t.header) + " |"]
    lines.append("|" + "|".join("---:" if a == "r" else ":---" for a in t.align) + "|")
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in t.rows]
    return "\n".join(lines)


def markdown(run, metrics: dict, figures: list[Path], source: str | None) -> str:
    parts = [f"# {TITLE}", ""]
    for title, table in tables(run, metrics, source):
        parts += [f"## {title}", "", markdown_table(table), ""]
    if figures:
        parts += ["## Figures", ""]
    for number, path in enumerate(figures, start=1):
        title, text = caption(path)
        parts += [f"### Figure {number}. {title}", "", f"![{_md_cell(title)}]({path.name})", ""]
        if text:
            parts += [text, ""]
    parts += ["All numbers are also in [metrics.json](metrics.json).", ""]
    return "\n".join(parts)


# -- html ----------------------------------------------------------------------------------
STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 1200px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .2em; }
h2 { margin-top: 1.6em; }
table { border-collapse: collapse; margin: .5em 0 1em; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; }
th { background: #f0f0f0; }
td.r, th.r { text-align: right; font-variant-numeric: tabular-nums; }
td.l, th.l { text-align: left; }
tbody tr:nth-child(even) { background: #fafafa; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.92em; color: #444; margin-top: .3em; }
nav a { margin-right: 1em; }
"""


def html_table(t: Table) -> str:
    esc = html.escape
    head = "".join(f'<th class="{a}">{esc(h)}</th>' for h, a in zip(t.header, t.align, strict=True))
    body = "".join(
        "<tr>" + "".join(f'<td class="{a}">{esc(c)}</td>' for c, a in zip(row, t.align, strict=True)) + "</tr>"
        for row in t.rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_page(run, metrics: dict, figures: list[Path], source: str | None) -> str:
    esc = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(TITLE)}</title><style>{STYLE}</style></head><body>",
        f"<h1>{esc(TITLE)}</h1>",
    ]
    if figures:
        links = "".join(f'<a href="#fig{n}">Figure {n}</a>' for n in range(1, len(figures) + 1))
        out.append(f"<nav>{links}</nav>")
    for title, table in tables(run, metrics, source):
        out += [f"<h2>{esc(title)}</h2>", html_table(table)]
    if figures:
        out.append("<h2>Figures</h2>")
    for number, path in enumerate(figures, start=1):
        title, text = caption(path)
        out.append(
            f'<figure id="fig{number}"><img src="{esc(path.name)}" alt="{esc(title)}">'
            f"<figcaption><b>Figure {number}. {esc(title)}.</b> {esc(text)}</figcaption></figure>"
        )
    out += ['<p>All numbers are also in <a href="metrics.json">metrics.json</a>.</p>', "</body></html>", ""]
    return "\n".join(out)


def write_page(run, metrics: dict, figures: list[Path], out_dir: Path, source: str | Path | None = None) -> list[Path]:
    """report.md and report.html in out_dir, showing `figures` (files in out_dir) in order."""
    out_dir = Path(out_dir)
    figures = [Path(f) for f in figures]
    src = str(source) if source is not None else None
    md, page = out_dir / "report.md", out_dir / "report.html"
    md.write_text(markdown(run, metrics, figures, src), encoding="utf-8")
    page.write_text(html_page(run, metrics, figures, src), encoding="utf-8")
    return [md, page]
