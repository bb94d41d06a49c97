"""A sweep's spec, its runs and their rows (no Dask, no ROS): the pure part of `irb1200 sweep`.

A spec (YAML) names `base` options for every run, a `grid` whose axes' Cartesian product
makes the runs, and optionally `random` axes drawn `runs` times from `seed`; with both, every
grid point is run with each draw (the same draws at every point). An option is one of
`irb1200 mission`'s (its long name, - as _), read from the mission's own parser; its vector
options are set whole or by component (payload_com_x, payload_inertia_ixx, ...); an axis
named NODE.PARAM, and `base: {set: {NODE.PARAM: value}}`, is a `--set`.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field

import numpy as np

SPEC_KEYS = {"base", "grid", "random"}
RANDOM_KEYS = {"runs", "seed", "axes"}
DISTRIBUTIONS = {"uniform", "choice"}
# the sweep's own business, not a run's option: where its files go, how it runs
NOT_OPTIONS = {"bag", "report", "log_dir", "inprocess", "set", "plots", "pin", "foxglove", "func"}


class SpecError(ValueError):
    """A spec the sweep refuses before any run starts."""


@dataclass(frozen=True)
class Option:
    name: str  # the mission's dest
    flag: str  # its --long-name
    kind: type | None  # float, str, or None for a switch
    size: int = 1  # a vector's length
    components: tuple[str, ...] = ()
    choices: tuple | None = None
    switch_value: object = None  # a store_true/false switch: the value the flag gives


def mission_options() -> dict[str, Option]:
    """`irb1200 mission`'s options a sweep may set, from its own parser."""
    from . import mission

    parser = argparse.ArgumentParser()
    mission.add_commands(parser.add_subparsers())
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices["mission"]
    out = {}
    for action in sub._actions:
        if action.dest in NOT_OPTIONS or not action.option_strings or action.dest == "help":
            continue
        flag = max(action.option_strings, key=len)
        if action.nargs == 0:  # a switch: the option's value is what the flag sets
            out[action.dest] = Option(action.dest, flag, None, switch_value=action.const)
            continue
        size = action.nargs if isinstance(action.nargs, int) else 1
        components = tuple(f"{action.dest}_{m.lower()}" for m in action.metavar) if size > 1 else ()
        out[action.dest] = Option(action.dest, flag, action.type or str, size, components,
                                  tuple(action.choices) if action.choices else None)
    return out


@dataclass
class Run:
    id: str
    values: dict[str, object]  # axis -> value
    options: dict[str, object] = field(default_factory=dict)  # option -> value (vectors whole)
    sets: dict[str, object] = field(default_factory=dict)  # NODE.PARAM -> value

    def argv(self, options: dict[str, Option]) -> list[str]:
        """The run's `irb1200 mission` arguments (its files and --inprocess aside)."""
        out: list[str] = []
        for name, value in self.options.items():
            opt = options[name]
            if opt.kind is None:
                if value != opt.switch_value:
                    raise SpecError(f"{name}: only {opt.switch_value!r} can be asked for (the flag {opt.flag})")
                out.append(opt.flag)
            elif opt.size > 1:
                out += [opt.flag, *(repr(float(v)) for v in value)]
            else:
                out += [opt.flag, repr(value) if isinstance(value, float) else str(value)]
        for key, value in self.sets.items():
            out += ["--set", f"{key}={json.dumps(value)}"]
        return out


@dataclass
class Spec:
    base: dict
    axes: list[str]
    runs: list[Run]
    digest: str  # of the spec's content: a DIR holds one sweep


def _finite(name: str, value):
    if isinstance(value, float) and not math.isfinite(value):
        raise SpecError(f"{name}: {value!r} is not a finite number")
    if isinstance(value, list):
        for v in value:
            _finite(name, v)
    return value


def _option_value(opt: Option, name: str, value):
    """The value converted as the mission's parser converts it, or SpecError."""
    _finite(name, value)
    if opt.kind is None:
        if not isinstance(value, bool):
            raise SpecError(f"{name}: true or false, got {value!r}")
        return value
    if opt.size > 1:
        if not isinstance(value, list) or len(value) != opt.size:
            raise SpecError(f"{name}: {opt.size} numbers, got {value!r}")
        return [_option_value(Option(name, opt.flag, opt.kind), name, v) for v in value]
    if isinstance(value, bool | list | dict) or value is None:
        raise SpecError(f"{name}: one value, got {value!r}")
    try:
        converted = opt.kind(value)
    except (TypeError, ValueError):
        raise SpecError(f"{name}: {value!r} is not a {opt.kind.__name__}") from None
    _finite(name, converted)
    if opt.choices and converted not in opt.choices:
        raise SpecError(f"{name}: {value!r} is not one of {', '.join(map(str, opt.choices))}")
    return converted


def _component(options: dict[str, Option], name: str) -> tuple[Option, int] | None:
    for opt in options.values():
        if name in opt.components:
            return opt, opt.components.index(name)
    return None


def _draws(random: dict) -> list[dict]:
    unknown = set(random) - RANDOM_KEYS
    if unknown:
        raise SpecError(f"random: unknown key(s) {', '.join(sorted(unknown))} (known: runs, seed, axes)")
    runs, seed, axes = random.get("runs"), random.get("seed", 0), random.get("axes")
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise SpecError(f"random.runs: a positive whole number, got {runs!r}")
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise SpecError(f"random.seed: a whole number, got {seed!r}")
    if not isinstance(axes, dict) or not axes:
        raise SpecError("random.axes: a mapping of axis to {uniform: [low, high]} or {choice: [values]}")
    rng = np.random.default_rng(seed)
    columns = {}
    for axis, dist in axes.items():
        if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
            raise SpecError(f"random.axes.{axis}: one of {{uniform: [low, high]}}, {{choice: [values]}}")
        kind, args = next(iter(dist.items()))
        if kind == "uniform":
            if (not isinstance(args, list) or len(args) != 2
                    or not all(isinstance(a, int | float) and not isinstance(a, bool) for a in args)
                    or not all(math.isfinite(a) for a in args) or not args[0] < args[1]):
                raise SpecError(f"random.axes.{axis}.uniform: [low, high] with low < high, got {args!r}")
            columns[axis] = [float(v) for v in rng.uniform(args[0], args[1], runs)]
        else:
            if not isinstance(args, list) or not args:
                raise SpecError(f"random.axes.{axis}.choice: a non-empty list, got {args!r}")
            columns[axis] = [args[int(i)] for i in rng.integers(0, len(args), runs)]
    return [{axis: column[i] for axis, column in columns.items()} for i in range(runs)]


def parse_spec(doc, options: dict[str, Option] | None = None) -> Spec:
    """The runs of a spec (a mapping, as YAML loads it); SpecError naming what is refused.
    Loads no body could have, and --set keys and types, are checked by the caller
    (sweep.check_runs): they need the config and the nodes."""
    options = options if options is not None else mission_options()
    if not isinstance(doc, dict):
        raise SpecError("a spec is a mapping with base, grid and random")
    unknown = set(doc) - SPEC_KEYS
    if unknown:
        raise SpecError(f"unknown key(s) {', '.join(sorted(unknown))} (known: base, grid, random)")
    base = doc.get("base") or {}
    grid = doc.get("grid") or {}
    if not isinstance(base, dict) or not isinstance(grid, dict):
        raise SpecError("base and grid are mappings")
    base_sets = base.get("set") or {}
    if not isinstance(base_sets, dict):
        raise SpecError("base.set: a mapping of NODE.PARAM to value")
    for axis, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SpecError(f"grid.{axis}: a non-empty list of values")
    draws = _draws(doc["random"]) if doc.get("random") is not None else [{}]
    axes = [*grid, *draws[0]]
    if len(set(axes)) != len(axes):
        raise SpecError("an axis is both in grid and in random")

    def place(run: Run, name: str, value, where: str) -> None:
        if "." in name:
            _finite(where, value)
            run.sets[name] = value
        elif name in options:
            run.options[name] = _option_value(options[name], where, value)
        elif (found := _component(options, name)) is not None:
            opt, i = found
            vector = run.options.setdefault(opt.name, [None] * opt.size)
            vector[i] = _option_value(Option(name, opt.flag, float), where, value)
        else:
            raise SpecError(f"{where}: no such option (mission options: {', '.join(sorted(options))}, their "
                            "components, or NODE.PARAM)")

    runs = []
    points = list(itertools.product(*grid.values())) if grid else [()]
    for point in points:
        for draw in draws:
            values = dict(zip(grid, point, strict=True)) | draw
            run = Run(f"{len(runs):04d}", values)
            for name, value in base.items():
                if name != "set":
                    place(run, name, value, f"base.{name}")
            for name, value in base_sets.items():
                if "." not in str(name):
                    raise SpecError(f"base.set.{name}: a NODE.PARAM key")
                place(run, name, value, f"base.set.{name}")
            for axis, value in values.items():
                place(run, axis, value, f"axis {axis}")
            runs.append(run)
    digest = hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return Spec(base, axes, runs, digest)


# a row's figures: column -> path in the mission's metrics.json
FIGURES = {
    "grip_error_mm": ("grip", "position_error_mm"),
    "grip_error_deg": ("grip", "angle_error_deg"),
    "mass_kg": ("load", "identified", "mass"),
    "true_mass_kg": ("load", "truth", "mass"),
    "mass_error_pct": ("load", "mass_error_pct"),
    "com_error_x_mm": ("load", "com_error_mm", 0),
    "com_error_y_mm": ("load", "com_error_mm", 1),
    "com_error_z_mm": ("load", "com_error_mm", 2),
    "moment_error_1_pct": ("load", "moment_error_pct", 0),
    "moment_error_2_pct": ("load", "moment_error_pct", 1),
    "moment_error_3_pct": ("load", "moment_error_pct", 2),
    "force_rms_error_n": ("polish", "force_rms_error_n"),
    "force_peak_n": ("polish", "force_peak_n"),
    "parts_per_hour": ("cycle", "parts_per_hour"),
    "mean_part_time_s": ("cycle", "mean_part_time_s"),
    "place_error_max_mm": ("cycle", "place_error_max_mm"),
    "tracking_max_deg": ("cycle", "tracking_max_deg"),
    "peak_torque_ratio": ("torque", "peak_ratio"),
    "saturated_segments": ("torque", "saturated_segments"),
    "sim_time_s": ("mission", "sim_time_s"),
    "real_time_factor": ("mission", "real_time_factor"),
}
RUN_COLUMNS = ("run", "state", "reason", "attempts")
PLACE_COLUMNS = ("worker", "host", "domain", "start", "wall_time_s")


def figures(metrics: dict) -> dict[str, object]:
    """The row's figures from a mission's metrics.json (absent ones empty), the COM error's
    length and the smallest clearance outside the planned contacts among them."""
    out: dict[str, object] = {}
    for column, path in FIGURES.items():
        value = metrics
        for key in path:
            try:
                value = value[key]
            except (KeyError, IndexError, TypeError):
                value = None
                break
        out[column] = value
    com = metrics.get("load", {}).get("com_error_mm")
    out["com_error_mm"] = round(float(np.linalg.norm(com)), 4) if com else None
    clearances = [c["clearance_mm"] for c in metrics.get("clearance", {}).values()]
    out["clearance_min_mm"] = min(clearances) if clearances else None
    parts = metrics.get("cycle", {}).get("parts", [])
    if parts:
        from irb1200_report.metrics import part_text

        out["parts"] = "; ".join(part_text(part) for part in parts)
    else:
        out["parts"] = None
    return out



def columns(axes: list[str]) -> list[str]:
    return [*RUN_COLUMNS[:1], *axes, *RUN_COLUMNS[1:], *FIGURES, "com_error_mm", "clearance_min_mm", "parts",
            *PLACE_COLUMNS]
