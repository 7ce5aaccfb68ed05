"""Dose-response: one condition per value of a perturbation's numeric parameter (``sfbench sweep``).

Each dose becomes an ordinary condition, ``<perturbation>-<param>-<value>``, written to
``<results>/.sweeps/<perturbation>-<param>.toml`` (kept, so the sweep's records stay keyed by their
definition like any TOML condition's and ``sfbench table --conditions-file`` reads them). Every
dose runs on the same scene keys, and under common random numbers a perturbation draws the same
numbers at every dose (a translation of 3 cm and one of 6 cm push the same way), so the curve of
one policy is paired along the doses.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import pandas as pd

from robustbench_sf.errors import SfbenchError

MAX_DOSES = 100
"""The most doses one sweep takes: each is a condition and a column of episodes."""


def parse_values(text: str) -> list[float]:
    """'0,0.03,0.06' or a range 'START:STOP:N' (N evenly spaced values, both ends included)."""
    try:
        if text.count(":") == 2:
            start, stop, n = text.split(":")
            n = int(n)
            if n < 2:
                raise ValueError
            if n > MAX_DOSES:
                raise SfbenchError(f"--values {text!r} asks for {n:,} doses; a sweep takes at most {MAX_DOSES}")
            values = [float(start) + i * (float(stop) - float(start)) / (n - 1) for i in range(n)]
        else:
            parts = text.split(",")
            if any(not v.strip() for v in parts):
                raise SfbenchError(f"--values {text!r} has an empty value; write numbers like 0,0.03,0.06")
            values = [float(v) for v in parts]
    except ValueError:
        raise SfbenchError(f"--values takes numbers like 0,0.03,0.06 or a range START:STOP:N, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise SfbenchError(f"--values must be finite numbers, got {text!r}")
    if len(values) > MAX_DOSES:
        raise SfbenchError(f"--values names {len(values):,} doses; a sweep takes at most {MAX_DOSES}")
    return sorted(dict.fromkeys(round(v, 10) for v in values))


def _declared_integer(cls, param: str) -> bool:
    """Whether ``cls.param`` is annotated as an integer (``int`` or ``int | None``): its doses are
    sent as integers (a control step, a count), never as floats the parameter would refuse."""
    import typing
    try:
        hint = typing.get_type_hints(cls).get(param)
    except Exception:  # an annotation that does not resolve: fall back to the default's type
        return False
    kinds = set(typing.get_args(hint)) or {hint}
    return int in kinds and float not in kinds


def _label(value: float) -> str:
    return f"{value:g}"


def sweep_conditions(perturbation: str, param: str, values: list[float], results: str | Path,
                     fixed: dict | None = None) -> tuple[Path, list[str]]:
    """Write the sweep's conditions file (merged with the doses already in it) and return its path
    and the condition names of ``values``, in dose order. Bad names or values: one line."""
    from robustbench_sf.protocol.conditions import NAME_PATTERN, Condition
    from robustbench_sf.registry import PERTURBATIONS

    cls = PERTURBATIONS.get(perturbation, allow_import=True)
    fields = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else {}
    if param not in fields:
        raise SfbenchError(f"perturbation '{perturbation}' has no parameter '{param}'; its parameters: "
                           f"{', '.join(fields) or '(none)'}")
    default = fields[param].default
    if isinstance(default, bool) or not isinstance(default, (int, float, type(None))):
        raise SfbenchError(f"'{perturbation}.{param}' is not numeric (default {default!r}); a sweep varies a number")
    integer = isinstance(default, int) or _declared_integer(cls, param)
    registry_name = cls.name
    path = Path(results) / ".sweeps" / f"{registry_name}-{param}.toml"
    existing = {}
    if path.is_file():
        try:
            existing = tomllib.loads(path.read_text()).get("conditions", {})
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise SfbenchError(f"{path}: not a sweep file sfbench can read ({exc}); move it aside") from None
        if not isinstance(existing, dict):
            raise SfbenchError(f"{path}: its [conditions] is not a table; move it aside")
    names = []
    for v in values:
        if integer and v != int(v):
            raise SfbenchError(f"'{perturbation}.{param}' is an integer; --values {_label(v)} is not one")
        value = int(v) if integer else float(v)
        name = f"{registry_name}-{param}-{_label(value)}"
        if not NAME_PATTERN.match(name):
            raise SfbenchError(f"sweep condition name {name!r} is not a valid condition name")
        params = {**(fixed or {}), param: value}
        Condition(name, "", ((perturbation, params),)).build()  # out-of-range doses fail here, in one line
        existing[name] = {"description": f"{registry_name} with {param} = {_label(value)} (sweep)",
                          "perturbations": [{"name": perturbation, **params}]}
        names.append(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_to_toml(existing))
    return path, names


def _to_toml(conditions: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'

    lines = []
    for name in sorted(conditions):
        spec = conditions[name]
        lines += [f"[conditions.{name!r}]".replace("'", '"'), f"description = {val(spec['description'])}",
                  "perturbations = [" + ", ".join("{" + ", ".join(f"{k} = {val(v)}" for k, v in p.items()) + "}"
                                                  for p in spec["perturbations"]) + "]", ""]
    return "\n".join(lines)


def dose_table(frame: pd.DataFrame, task: str, names: list[str], values: list[float], param: str) -> pd.DataFrame:
    """One row per (policy, dose): success (rate), Wilson 95 % interval, n, successes (count)."""
    from robustbench_sf.analysis.stats import wilson

    rows = []
    frame = frame[frame["task"] == task]
    for pol in sorted(frame["policy"].unique()):
        for name, v in zip(names, values):
            g = frame[(frame["policy"] == pol) & (frame["condition"] == name)]["success"].astype(bool)
            lo, hi = wilson(int(g.sum()), len(g)) if len(g) else (float("nan"), float("nan"))
            rows.append({"policy": pol, param: v, "success": g.mean() if len(g) else float("nan"), "lo": lo,
                         "hi": hi, "n": len(g), "successes": int(g.sum())})
    return pd.DataFrame(rows)


def dose_markdown(table: pd.DataFrame, param: str) -> str:
    doses = sorted(table[param].unique())
    lines = ["| policy | " + " | ".join(f"{param} = {_label(v)}" for v in doses) + " |",
             "|---|" + "---|" * len(doses)]
    for pol, g in table.groupby("policy", sort=True):
        cells = []
        for v in doses:
            r = g[g[param] == v].iloc[0]
            cells.append("-" if not r["n"] else f"{100 * r['success']:.0f} [{100 * r['lo']:.0f}-{100 * r['hi']:.0f}] "
                         f"n={int(r['n'])}")
        lines.append(f"| {pol} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def halving_lines(table: pd.DataFrame, param: str) -> list[str]:
    """One line per policy: the dose at which its success halves, with its 95 % interval
    (``robustbench_sf.analysis.half_dose``), for policies measured at dose 0."""
    from robustbench_sf.analysis.half_dose import describe, half_dose

    lines = []
    for pol, g in table.groupby("policy", sort=True):
        g = g[g["n"] > 0].sort_values(param)
        points = [(float(r[param]), int(r["successes"]), int(r["n"])) for _, r in g.iterrows()]
        if points and points[0][0] == 0.0:
            base = 100 * points[0][1] / points[0][2]
            where = describe(half_dose(points))
            lines.append(f"- {pol}: {where} ({param}; target {base / 2:.0f} %, half its {base:.0f} % at 0)")
    return lines


def plot_doses(table: pd.DataFrame, param: str, title: str, png: str | Path) -> Path:
    """Success against dose, one line per policy, its Wilson 95 % band shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for pol, g in table.groupby("policy", sort=True):
        g = g[g["n"] > 0].sort_values(param)
        n = f"n={int(g['n'].min())}" if len(g) and g["n"].min() == g["n"].max() else f"n={int(g['n'].min())}-" \
            f"{int(g['n'].max())}" if len(g) else ""
        ax.plot(g[param], 100 * g["success"], marker="o", label=f"{pol} ({n})")
        ax.fill_between(g[param], 100 * g["lo"], 100 * g["hi"], alpha=0.15)
    ax.set_xlabel(param)
    ax.set_ylabel("success % (Wilson 95 %)")
    ax.set_ylim(-3, 103)
    ax.set_title(title)
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), frameon=False)
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return png
