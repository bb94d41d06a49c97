"""The report's page: report.md and report.html, read top to bottom: the outcome and the
headline figures against their targets, the mission in 3-D (the GIF), a section per task with
its figures beside its numbers (its tracking, and what it measured: the grip, the load, the
contact force, its clearance), then the figures of the whole mission in the cell.

The targets are the parameter file's (the grip tolerance, the polishing force) and the run's
own (the true load, the real-time factor it asked for). Both files sit next to the figures
and link them by file name, so the directory can be moved or zipped as a whole; the HTML
needs nothing else (inline style, no scripts, no web fonts). No ROS here.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from pathlib import Path

from irb1200_description import params as params_mod
from irb1200_description.load import LOAD_KEYS

from .context import task_of, task_title
from .labels import ANIMATION, FigureText, figure_text
from .metrics import last_estimate, payload_estimate

TITLE = "IRB 1200 mission report"
OPENING = ("outcome", "view")  # the page's first parts, side by side on a wide screen
JOINT_COLUMNS = (1, 2, 3)  # joints whose tracking error the tracking tables list
GRIP_TASK = "pick"  # the task that closes the gripper: its section shows the grip
# metrics.json's sections placed by name
KNOWN_SECTIONS = ("segments", "grip", "mission", "clearance", "payload", "load", "cycle", "torque")


@dataclass
class Table:
    header: list[str]
    rows: list[list[str]]
    align: list[str]  # "l" or "r" per column


@dataclass
class Section:
    """A part of the page: its id and heading, the figures (files beside the page, with their
    text) and, beside them, the numbers (tables under their headings; "": no heading)."""

    key: str
    title: str
    figures: list[tuple[Path, FigureText]] = field(default_factory=list)
    tables: list[tuple[str, Table]] = field(default_factory=list)


def _num(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}f}"


def _met(ok: bool) -> str:
    return "yes" if ok else "no"


# -- the outcome -----------------------------------------------------------------------------
def mission_row(metrics: dict, statuses: list[dict]) -> list[str]:
    m = metrics.get("mission", {})
    state = str(m.get("state", "unknown"))
    reason = next((s.get("reason") for s in reversed(statuses) if s.get("task") == "mission"
                   and s.get("state") == state), "")
    result = state + (f" ({reason})" if reason else "")
    if "sim_time_s" in m:
        result += f" at {_num(m['sim_time_s'])} s of sim time"
    return ["mission", result, "succeeded", _met(state == "succeeded")]


def grip_row(metrics: dict, params: params_mod.Params) -> list[str] | None:
    g = metrics.get("grip")
    if not g:
        return None
    tolerance = params.tasks.grip_tolerance  # what the pick checks before it closes the gripper
    mm, deg = 1000 * tolerance.position, tolerance.angle_deg
    return ["grip error vs g_pick", f"{_num(g['position_error_mm'], 4)} mm, {_num(g['angle_error_deg'], 4)} deg",
            f"≤ {mm:g} mm, ≤ {deg:g} deg", _met(g["position_error_mm"] <= mm and g["angle_error_deg"] <= deg)]


def load_row(metrics: dict, statuses: list[dict]) -> list[str] | None:
    est = payload_estimate(statuses)
    if est is None:
        return None
    m, s = est
    truth = metrics.get("load", {}).get("truth")
    if not truth:
        return ["identified load mass", f"{_num(m, 4)} ± {_num(s, 4)} kg", "the true load: not recorded", ""]
    return ["identified load mass", f"{_num(m, 4)} ± {_num(s, 4)} kg ({metrics['load']['mass_error_pct']:+g} %)",
            f"the true {_num(truth['mass'], 4)} kg within ± 2σ", _met(abs(m - truth["mass"]) <= 2 * s)]


def polish_row(metrics: dict, params: params_mod.Params) -> list[str] | None:
    p = metrics.get("polish")
    if p is None:
        return None
    target = f"{params.tasks.polish.force:g} N along the contact normal"
    if not p.get("contact"):
        return ["polishing force", "no contact", target, "no"]
    return ["polishing force", f"{_num(p['force_min_n'], 4)} … {_num(p['force_max_n'], 4)} N, RMS error "
            f"{_num(p['force_rms_error_n'], 4)} N (judged window)", target, ""]


def clearance_row(metrics: dict) -> list[str] | None:
    if not metrics.get("clearance"):
        return None
    task, c = min(metrics["clearance"].items(), key=lambda item: item[1]["clearance_mm"])
    return ["clearance", f"{_num(c['clearance_mm'], 1)} mm ({task}: {c['closest']})",
            "> 0 mm outside the planned contacts", _met(c["clearance_mm"] > 0)]


def speed_row(metrics: dict) -> list[str] | None:
    m = metrics.get("mission", {})
    if "real_time_factor" not in m:
        return None
    asked = m.get("options", {}).get("real_time_factor")
    if asked is None:
        target = "not recorded"
    else:  # the plant's throttle (mission --real-time-factor): 0 runs as fast as it can
        target = f"{asked:g} (the plant's throttle)" if asked > 0 else "as fast as possible (the plant unthrottled)"
    return ["real-time factor", f"{_num(m['real_time_factor'])} ({_num(m['sim_time_s'])} s of sim time "
            f"in {_num(m['wall_time_s'])} s)", target, ""]


def cycle_row(metrics: dict) -> list[str] | None:
    c = metrics.get("cycle", {})
    if "parts_per_hour" not in c:
        return None
    return ["parts per hour", f"{_num(c['parts_per_hour'], 1)} ({c['placed']} placed, {c['rejected']} set aside, "
            f"{_num(c['cycle_time_s'])} s)", "", ""]


def torque_row(metrics: dict) -> list[str] | None:
    t = metrics.get("torque")
    if t is None:
        return None
    return ["joint torques", f"largest |τ|/τ_max {_num(t['peak_ratio'])} ({t['peak_segment']}), "
            f"{t['saturated_segments']} segments at a limit", "no segment at a limit",
            _met(t["saturated_segments"] == 0)]


def outcome_table(metrics: dict, statuses: list[dict], params: params_mod.Params) -> Table:
    """The outcome and the headline figures, each beside its target; "met" where the target is a bound."""
    rows = [mission_row(metrics, statuses)]
    rows += [row for row in (cycle_row(metrics), grip_row(metrics, params), load_row(metrics, statuses),
                             polish_row(metrics, params), clearance_row(metrics), torque_row(metrics),
                             speed_row(metrics)) if row is not None]
    return Table(["", "result", "target", "met"], rows, ["l", "l", "l", "l"])


def cycle_table(cycle: dict, params: params_mod.Params) -> Table:
    """A cycle's parts, one column each: result, time, each task's share, where it came to rest."""
    parts = cycle["parts"]
    tasks = list(dict.fromkeys(task for part in parts for task in part["tasks_s"]))
    rows = [["result"] + [part["state"] for part in parts],
            ["cycle time (s)"] + [_num(part["cycle_time_s"]) for part in parts]]
    rows += [[f"{task} (s, share)"] + [f"{_num(part['tasks_s'][task])} ({part['share_pct'][task]:.0f} %)"
                                       if task in part["tasks_s"] else "–" for part in parts] for task in tasks]
    polish = [part.get("polish", {}) for part in parts]
    rows += [["polish force RMS error (N)"] + [_num(f.get("force_rms_error_n"), 4) for f in polish],
             ["polish force peak (N)"] + [_num(f.get("force_peak_n"), 3) for f in polish]]
    tol = params.tasks.grip_tolerance
    rows += [[f"from its slot (mm, ≤ {1000 * tol.position:g})"] + [_num(part.get("place_error_mm")) for part in parts],
             ["above the desk (mm)"] + [_num(part.get("height_above_desk_mm")) for part in parts],
             [f"tilt (deg, ≤ {tol.angle_deg:g})"] + [_num(part.get("tilt_deg")) for part in parts]]
    return Table(["part"] + [str(part["part"]) for part in parts], rows, ["l"] + ["r"] * len(parts))


# -- a task's numbers ----------------------------------------------------------------------
def tracking_table(segments: list[dict]) -> Table:
    """A task's segments side by side: law, time, samples, RMS and max tracking error of joints 1-3."""
    tracks = [seg.get("tracking", {}) for seg in segments]
    rows = [
        ["law"] + [seg.get("law", "") for seg in segments],
        ["start (s)"] + [_num(seg.get("start_s")) for seg in segments],
        ["duration (s)"] + [_num(seg.get("duration_s")) for seg in segments],
        ["samples"] + [str(tr.get("samples", 0)) for tr in tracks],
    ]
    for key, name in (("rms_deg", "RMS"), ("max_deg", "max")):
        rows += [[f"{name} θ{i} (deg)"] + [_num(tr[key][i - 1], 4) if key in tr else "–" for tr in tracks]
                 for i in JOINT_COLUMNS]
    rows.append(["largest |τ|/τ_max"] + [_num(seg.get("peak_torque_ratio")) + (" (at the limit)"
                                          if seg.get("torque_saturated") else "") for seg in segments])
    header = ["segment"] + [seg.get("label", "").split("/", 1)[-1] for seg in segments]
    return Table(header, rows, ["l"] + ["r"] * len(segments))


def grip_table(metrics: dict) -> Table | None:
    g = metrics.get("grip")
    if not g:
        return None
    rows = [
        ["gripper closed at", f"tick {g.get('tick')}"],
        ["tool position error vs g_pick", f"{_num(g.get('position_error_mm'), 4)} mm"],
        ["tool orientation error vs g_pick", f"{_num(g.get('angle_error_deg'), 4)} deg"],
    ]
    return Table(["", "value"], rows, ["l", "r"])


def clearance_table(clearance: dict) -> Table:
    rows = [["smallest distance (every recorded tick)", f"{_num(clearance['clearance_mm'], 1)} mm"],
            ["closest pair", clearance["closest"]]]
    return Table(["", "value"], rows, ["l", "r"])


def estimate_table(metrics: dict, statuses: list[dict]) -> Table | None:
    """The load's mass with its standard error, the regressor's condition, the errors against the truth."""
    est = payload_estimate(statuses)
    if est is None:
        return None
    m, s = est
    rows = [
        ["estimated mass ± standard error", f"{_num(m, 4)} ± {_num(s, 4)} kg"],
        ["± 2σ interval (≈ 95 %)", f"{_num(m - 2 * s, 4)} … {_num(m + 2 * s, 4)} kg"],
    ]
    load = metrics.get("load", {})
    if "condition" in load:
        rows.append(["regressor condition number", _scalar(load["condition"])])
    if "truth" in load:
        rows += [
            ["mass error vs the truth (%)", f"{load['mass_error_pct']:+g}"],
            ["COM error, x y z (mm)", ", ".join(f"{e:+g}" for e in load["com_error_mm"])],
            ["principal moments' errors (%)", ", ".join(f"{e:+g}" for e in load["moment_error_pct"])],
        ]
    return Table(["", "value"], rows, ["l", "r"])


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


def load_tables(metrics: dict, statuses: list[dict]) -> list[tuple[str, Table]]:
    """The load, in one place: its mass estimate, then every parameter against the truth."""
    tables = [t for t in (estimate_table(metrics, statuses), load_table(metrics)) if t is not None]
    return [("Identified load (tool0; inertia about the COM)" if k == 0 else "", t) for k, t in enumerate(tables)]


def other_tables(metrics: dict) -> list[tuple[str, str, Table]]:
    """(its name, heading, table) of any other section of metrics.json that is a flat mapping
    (e.g. a task's own figures, under the task's name)."""
    out = []
    for key, value in metrics.items():
        if key in KNOWN_SECTIONS or not isinstance(value, dict):
            continue
        rows = [[_key(str(k)), _scalar(v)] for k, v in value.items() if not isinstance(v, dict | list)]
        if rows:
            out.append((key, key.replace("_", " ").capitalize(), Table(["", "value"], rows, ["l", "r"])))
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


# -- the page's parts ----------------------------------------------------------------------
def sections(run, metrics: dict, figures: list[Path], params: params_mod.Params) -> list[Section]:
    """The page's parts in reading order: the outcome, the mission in 3-D, a section per task (in
    mission order: its figures, its tracking, and whatever it measured), the whole mission."""
    shown = [(path, figure_text(path)) for path in figures]
    outcome = Section("outcome", "Outcome", tables=[("", outcome_table(metrics, run.statuses, params))])
    view = Section("view", "The mission in 3-D", figures=[(p, t) for p, t in shown if p.name == ANIMATION[0]])
    segments: dict[str, list[dict]] = {}
    for seg in metrics.get("segments", []):
        segments.setdefault(task_of(seg.get("label", "")), []).append(seg)
    tasks = {name: Section(name, task_title(name), tables=[("Joint tracking (actual − reference, joints 1–3)",
                                                             tracking_table(segs))])
             for name, segs in segments.items()}
    whole = Section("mission", "The whole mission in the cell")
    cycle = Section("cycle", "The cycle, part by part")
    if metrics.get("cycle", {}).get("parts"):
        cycle.tables.append(("", cycle_table(metrics["cycle"], params)))
        for part in metrics["cycle"]["parts"]:
            if part["reason"]:
                cycle.tables.append((f"Part {part['part']}", Table(["", ""], [["set aside", part["reason"]]],
                                                                   ["l", "l"])))

    def section_of(task: str) -> Section:
        return tasks.get(task, whole)

    for path, text in shown:
        if path.name != ANIMATION[0]:
            section_of(text.task).figures.append((path, text))
    grip = grip_table(metrics)
    if grip is not None:
        section_of(GRIP_TASK).tables.append(("Grip", grip))
    for task, clearance in metrics.get("clearance", {}).items():
        section_of(task).tables.append(("Clearance outside the planned contacts", clearance_table(clearance)))
    estimate = last_estimate(run.statuses)
    section_of(estimate["task"] if estimate else "").tables.extend(load_tables(metrics, run.statuses))
    for name, title, table in other_tables(metrics):
        section_of(name).tables.append((title, table))
    return [s for s in (outcome, view, cycle, *tasks.values(), whole) if s.figures or s.tables]


def lead(bag: str | None, metrics_link: str) -> str:
    """The line under the title: where the numbers come from, and where all of them are."""
    return (f"From the bag {bag}. " if bag else "") + f"Every number is also in {metrics_link}."


# -- markdown ------------------------------------------------------------------------------
def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(t: Table) -> str:
    lines = ["| " + " | ".join(_md_cell(h) or " " for h in t.header) + " |"]
    lines.append("|" + "|".join("---:" if a == "r" else ":---" for a in t.align) + "|")
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in t.rows]
    return "\n".join(lines)


def markdown(parts: list[Section], source: str | None) -> str:
    out = [f"# {TITLE}", "", lead(f"`{source}`" if source else None, "[metrics.json](metrics.json)"), ""]
    for part in parts:
        out += [f"## {part.title}", ""]
        for path, text in part.figures:
            out += [f"![{_md_cell(text.title)}]({path.name})", "", f"**{text.title}.** {text.caption}".rstrip(), ""]
        for title, table in part.tables:
            out += ([f"### {title}", ""] if title else []) + [markdown_table(table), ""]
    return "\n".join(out)


# -- html ----------------------------------------------------------------------------------
STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 1.5em auto;
       max-width: 1240px; padding: 0 1em; color: #222; line-height: 1.4; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .2em; margin-bottom: .3em; }
h2 { margin: 1.6em 0 .5em; border-bottom: 1px solid #e4e4e4; }
h3 { font-size: 1em; margin: 1em 0 .3em; }
nav { margin: .6em 0 1em; }
nav a { margin-right: 1.1em; white-space: nowrap; }
table { border-collapse: collapse; margin: .3em 0 .8em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: .2em .55em; }
th { background: #f0f0f0; }
td.r, th.r { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.l, th.l { text-align: left; }
td:first-child { white-space: nowrap; }
tbody tr:nth-child(even) { background: #fafafa; }
td.yes { color: #176f2c; font-weight: 600; }
td.no { color: #b00020; font-weight: 600; }
.side, .opening { display: grid; grid-template-columns: minmax(0, 3fr) minmax(18em, 2fr); gap: 1.5em;
                  align-items: start; }
.opening { grid-template-columns: minmax(0, 1fr) auto; }
.opening figure { max-width: 402px; }  /* the GIF at its own 400 px, never scaled up */
@media (max-width: 900px) { .side, .opening { grid-template-columns: minmax(0, 1fr); } }
figure { margin: 0 0 1.2em; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.88em; color: #444; margin-top: .3em; }
"""


def html_table(t: Table) -> str:
    esc = html.escape
    head = "".join(f'<th class="{a}">{esc(h)}</th>' for h, a in zip(t.header, t.align, strict=True))
    met = len(t.header) - 1 if t.header[-1] == "met" else -1  # the outcome's yes / no, coloured
    body = "".join(
        "<tr>" + "".join(f'<td class="{a}{f" {c}" if k == met and c else ""}">{esc(c)}</td>'
                         for k, (c, a) in enumerate(zip(row, t.align, strict=True))) + "</tr>"
        for row in t.rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_figure(path: Path, text: FigureText) -> str:
    esc = html.escape
    return (f'<figure><a href="{esc(path.name)}"><img src="{esc(path.name)}" alt="{esc(text.title)}"></a>'
            f"<figcaption><b>{esc(text.title)}.</b> {esc(text.caption)}</figcaption></figure>")


def html_section(part: Section) -> str:
    esc = html.escape
    figures = "".join(html_figure(path, text) for path, text in part.figures)
    tables = "".join((f"<h3>{esc(title)}</h3>" if title else "") + html_table(table) for title, table in part.tables)
    if figures and tables:  # the numbers beside the figures
        body = f'<div class="side"><div>{figures}</div><div>{tables}</div></div>'
    else:
        body = figures + tables
    return f'<section id="{esc(part.key)}"><h2>{esc(part.title)}</h2>{body}</section>'


def html_page(parts: list[Section], source: str | None) -> str:
    esc = html.escape
    links = "".join(f'<a href="#{esc(part.key)}">{esc(part.title)}</a>' for part in parts)
    metrics_link = '<a href="metrics.json">metrics.json</a>'
    opening = [html_section(part) for part in parts if part.key in OPENING]
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(TITLE)}</title><style>{STYLE}</style></head><body>",
        f"<h1>{esc(TITLE)}</h1>",
        f"<p>{lead(f'<code>{esc(source)}</code>' if source else None, metrics_link)}</p>",
        f"<nav>{links}</nav>",
        f'<div class="opening">{"".join(opening)}</div>' if len(opening) > 1 else "".join(opening),
        *(html_section(part) for part in parts if part.key not in OPENING),
        "</body></html>",
        "",
    ])


def write_page(run, metrics: dict, figures: list[Path], out_dir: Path, source: str | Path | None = None,
               params: params_mod.Params | None = None) -> list[Path]:
    """report.md and report.html in out_dir, showing `figures` (files in out_dir) each in its part."""
    out_dir = Path(out_dir)
    parts = sections(run, metrics, [Path(f) for f in figures], params or params_mod.load())
    src = str(source) if source is not None else None
    md, page = out_dir / "report.md", out_dir / "report.html"
    md.write_text(markdown(parts, src), encoding="utf-8")
    page.write_text(html_page(parts, src), encoding="utf-8")
    return [md, page]
