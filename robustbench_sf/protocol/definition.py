"""A protocol: everything a benchmark's tables, report and ``reproduce`` take from a paper, as one
registered object. The core knows no protocol by name; it asks ``current()``.

A protocol owns
    conditions          what ``reproduce`` runs by default, in order (registered condition names)
    default_condition   the in-distribution condition (``run``'s default, the base of paired effects)
    default_task        the task commands use when no --task is given
    level_name          what ``--level N`` stands for (e.g. "level{n}")
    policies            what ``reproduce`` trains and runs by default
    tables              its table layouts (``TableLayout``; rows listed as data)
    report              (layout, section title) pairs the report and ``reproduce`` write, in order
    comparisons         (policy a, policy b) pairs the report tests on paired episodes
    summary             (sighted, blind control) of the one-line-per-task summary table, or None
    latency_baseline    the policy latency ratios are taken to, or None
    overrides           profile -> policy -> config fields (each policy's config class checks them)
    task_demos          profile -> task -> demo count, where a task needs another than the profile's
    policy_epochs       profile -> policy -> training epochs, where a method needs another budget than
                        the profile's (declared, so a table's rows say what each method was trained for)
    demo_conditions     profile -> task -> the condition the expert's demos are recorded under, where
                        the protocol trains on demos that cover a shift (e.g. the arm started where
                        init_joints puts it); the default demos are never perturbed

Built-in protocols are entry points in group ``sfbench.protocols`` (the paper's:
``robustbench_sf.protocols.slotflow_paper``); a user's is a plugin's entry point or a TOML file
(``load_toml``). ``sfbench --protocol NAME_OR_FILE`` (or ``SFBENCH_PROTOCOL``, which spawned
workers inherit) picks one; the default is the one protocol sfbench ships.
"""
from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from robustbench_sf.errors import SfbenchError
from robustbench_sf.protocol.table_layouts import TableLayout, parse_layout, plugin_layouts
from robustbench_sf.protocol.table_layouts import load_toml as load_layouts
from robustbench_sf.util.inputs import read_text

ENV = "SFBENCH_PROTOCOL"


@dataclass(frozen=True)
class Protocol:
    name: str
    default_condition: str
    conditions: tuple[str, ...]
    policies: tuple[str, ...]
    tables: dict[str, TableLayout] = field(default_factory=dict)
    report: tuple[tuple[str, str], ...] = ()
    comparisons: tuple[tuple[str, str], ...] = ()
    summary: tuple[str, str] | None = None
    latency_baseline: str | None = None
    overrides: dict[str, dict[str, dict]] = field(default_factory=dict)
    task_demos: dict[str, dict[str, int]] = field(default_factory=dict)
    policy_epochs: dict[str, dict[str, int]] = field(default_factory=dict)
    """profile -> policy -> epochs that policy trains for at that profile (default: the profile's)."""
    demo_conditions: dict[str, dict[str, str]] = field(default_factory=dict)
    """profile -> task -> condition its demos are recorded under (default: none, unperturbed demos)."""
    default_task: str | None = None
    expert: str | None = None
    """The privileged policy that checks a scene is feasible (``selftest``, the sweeps' expert curve)."""
    level_name: str | None = None
    """``--level N`` means the condition ``level_name.format(n=N)`` (None: no such shorthand)."""
    description: str = ""
    conditions_file: str | None = None
    """The protocol TOML itself when it defines ``[conditions.*]``: every command that takes
    ``--protocol`` knows them, as if passed as ``--conditions-file``."""
    variant_of: str | None = None
    """The protocol this one declares a variant of (e.g. the same conditions and methods, trained on
    other demos): shipped beside it, chosen only by name (``--protocol NAME``), never the default;
    its rows are trained and run anew (their own checkpoints and demo sets), never pooled with its
    parent's."""

    def level(self, n: int) -> str:
        if self.level_name is None:
            raise SfbenchError(f"protocol {self.name!r} defines no --level shorthand; name a condition with -c")
        return self.level_name.format(n=n)

    def __post_init__(self) -> None:
        if self.default_condition not in self.conditions:
            raise SfbenchError(f"protocol {self.name!r}: default_condition {self.default_condition!r} "
                               f"is not one of its conditions")
        for kind, _ in self.report:
            if kind not in self.tables:
                raise SfbenchError(f"protocol {self.name!r}: report names the table {kind!r}, which it does "
                                   f"not define")

    def policy_overrides(self, profile: str, policy: str, config_fields: set[str]) -> dict:
        """The config fields this protocol sets for ``policy`` at ``profile``; a field the policy's
        config does not have is a one-line error, never skipped."""
        wanted = self.overrides.get(profile, {}).get(policy, {})
        unknown = sorted(set(wanted) - config_fields)
        if unknown:
            raise SfbenchError(f"protocol {self.name!r} sets {', '.join(unknown)} for policy {policy!r} at "
                               f"profile {profile!r}, which its config does not have")
        return dict(wanted)


def protocols():
    """The registry of protocols (entry point group ``sfbench.protocols``)."""
    from robustbench_sf.registry import PROTOCOLS

    return PROTOCOLS


def current() -> Protocol:
    """The protocol this process uses: ``SFBENCH_PROTOCOL`` (a registered name or a TOML file),
    else the one protocol sfbench ships."""
    return get(os.environ.get(ENV) or None)


@lru_cache(maxsize=16)
def _cached(name: str, mtime: float) -> Protocol:
    if name.endswith(".toml"):
        return load_toml(name)
    obj = protocols().get(name)
    if not isinstance(obj, Protocol):
        raise SfbenchError(f"protocol '{name}' is not a robustbench_sf.protocol.definition.Protocol")
    return obj


def get(name: str | None = None) -> Protocol:
    """The protocol ``name`` (registered, or a path to a TOML file); None: sfbench's own."""
    if name is None:
        registry = protocols()
        own = [n for n in registry.builtin_names() if getattr(registry.get(n), "variant_of", None) is None]
        if len(own) != 1:
            raise SfbenchError(f"sfbench ships {len(own)} protocols ({', '.join(own)}); name one with --protocol")
        name = own[0]
    mtime = 0.0
    if name.endswith(".toml"):
        try:
            mtime = Path(name).stat().st_mtime
        except OSError as exc:
            raise SfbenchError(f"protocol file {name}: {exc.strerror or exc}") from exc
    return _cached(name, mtime)


def _str_list(value, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SfbenchError(f"{where} must be a list of names")
    return tuple(value)


def _pairs(value, where: str) -> tuple[tuple[str, str], ...]:
    if not isinstance(value, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p) for p in value):
        raise SfbenchError(f"{where} must be a list of [name, name] pairs")
    return tuple((a, b) for a, b in value)


def load_toml(path: str | Path) -> Protocol:
    """A protocol from a TOML file::

        [protocol]
        name = "lab"
        default_condition = "level0"
        conditions = ["level0", "level2"]
        policies = ["expert", "random"]
        report = [["lab", "Lab table"]]          # (table, section title)
        comparisons = [["expert", "random"]]     # optional
        summary = ["expert", "random"]           # optional: (sighted, blind control)
        latency_baseline = "expert"              # optional

        [tables.lab]                             # as in a conditions file; rows: "all" or names
        columns = ["level0", ["level2", "Level 2"]]
        rows = ["expert", "random"]

        [overrides.quick.a2a]                    # optional: profile -> policy -> config fields
        feat_dim = 64

        [epochs.quick]                           # optional: profile -> policy -> training epochs
        fm_dit = 30

        [demos.quick]                            # optional: profile -> task -> the condition its
        push_cube = "lab_joints"                 # demos are recorded under

        [conditions.lab_joints]                  # optional: conditions, as in a conditions file
        perturbations = [{name = "init_joints", std = 0.05}]

    Conditions are the registered ones, the file's own ``[conditions.*]`` (known to every command
    run with ``--protocol FILE``) and those of a ``--conditions-file``."""
    try:
        doc = tomllib.loads(read_text(path, "protocol file"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise SfbenchError(f"{path}: cannot read the protocol: {exc}") from exc
    head = doc.get("protocol")
    if not isinstance(head, dict):
        raise SfbenchError(f"{path}: no [protocol] table")
    known = {"name", "default_condition", "conditions", "policies", "report", "comparisons", "summary",
             "latency_baseline", "description", "default_task", "level_name", "expert"}
    extra = sorted(set(head) - known)
    if extra:
        raise SfbenchError(f"{path}: unknown [protocol] key {extra[0]!r}; valid: {', '.join(sorted(known))}")
    for key in ("name", "default_condition", "conditions", "policies"):
        if key not in head:
            raise SfbenchError(f"{path}: [protocol] needs {key!r}")
    where = f"{path}: [protocol]"
    tables = doc.get("tables", {})
    if not isinstance(tables, dict):
        raise SfbenchError(f"{path}: 'tables' must be a table of [tables.NAME] sections")
    overrides = doc.get("overrides", {})
    if not isinstance(overrides, dict) or not all(
            isinstance(v, dict) and all(isinstance(o, dict) for o in v.values()) for v in overrides.values()):
        raise SfbenchError(f"{path}: overrides must be [overrides.PROFILE.POLICY] tables")
    policy_epochs = _policy_epochs(doc.get("epochs", {}), path)
    demo_conditions = _demo_conditions(doc.get("demos", {}), path)
    for key in ("latency_baseline", "default_task", "level_name", "expert", "description"):
        if key in head and not isinstance(head[key], str):
            raise SfbenchError(f"{where} {key} must be a string, got {type(head[key]).__name__}")
    if "level_name" in head:
        _check_level_name(head["level_name"], where)
    summary = head.get("summary")
    return Protocol(
        name=str(head["name"]), default_condition=str(head["default_condition"]),
        conditions=_str_list(head["conditions"], f"{where} conditions"),
        policies=_str_list(head["policies"], f"{where} policies"),
        tables={n: parse_layout(spec, f"{path}: table {n!r}") for n, spec in tables.items()},
        report=_pairs(head.get("report", []), f"{where} report"),
        comparisons=_pairs(head.get("comparisons", []), f"{where} comparisons"),
        summary=_pairs([summary], f"{where} summary")[0] if summary is not None else None,
        latency_baseline=head.get("latency_baseline"), overrides=overrides, policy_epochs=policy_epochs,
        demo_conditions=demo_conditions,
        default_task=head.get("default_task"), level_name=head.get("level_name"), expert=head.get("expert"),
        description=str(head.get("description", "")),
        conditions_file=str(path) if doc.get("conditions") else None)


def _policy_epochs(value, path) -> dict[str, dict[str, int]]:
    """``[epochs.PROFILE]`` tables of ``policy = epochs`` (positive integers), checked."""
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise SfbenchError(f"{path}: epochs must be [epochs.PROFILE] tables of policy = epochs")
    for profile, table in value.items():
        for policy, n in table.items():
            if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
                raise SfbenchError(f"{path}: [epochs.{profile}] {policy} must be a positive integer, got {n!r}")
    return {profile: dict(table) for profile, table in value.items()}


def _demo_conditions(value, path) -> dict[str, dict[str, str]]:
    """``[demos.PROFILE]`` tables of ``task = "condition"``, checked (the condition is resolved when
    the demos are recorded, so a misspelt one fails there, before any episode)."""
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise SfbenchError(f"{path}: demos must be [demos.PROFILE] tables of task = \"condition\"")
    for profile, table in value.items():
        for task, name in table.items():
            if not isinstance(name, str) or not name:
                raise SfbenchError(f"{path}: [demos.{profile}] {task} must be a condition name, got {name!r}")
    return {profile: dict(table) for profile, table in value.items()}


def _check_level_name(text: str, where: str) -> None:
    """``level_name`` is a condition name with one ``{n}`` placeholder (``"level{n}"``)."""
    import string
    try:
        fields = {f for _, f, _, _ in string.Formatter().parse(text) if f is not None}
        text.format(n=0)
    except (KeyError, IndexError, ValueError, AttributeError):
        fields = None
    if fields != {"n"}:
        raise SfbenchError(f"{where} level_name {text!r} must hold one {{n}} placeholder, e.g. \"level{{n}}\"")


def builtin_layouts() -> dict[str, TableLayout]:
    """The current protocol's table layouts, then the ones plugins register (``sfbench.tables``)."""
    return {**current().tables, **plugin_layouts()}


def all_layouts(extra_file: str | Path | None = None) -> dict[str, TableLayout]:
    """Built-in layouts plus a conditions TOML file's ``[tables.*]``."""
    out = builtin_layouts()
    if extra_file:
        out.update(load_layouts(extra_file, out))
    return out


def get_layout(name: str, extra_file: str | Path | None = None) -> TableLayout:
    """The layout ``name``; a one-line error listing the valid ones (``all`` included)."""
    layouts = all_layouts(extra_file)
    if name not in layouts:
        raise SfbenchError(f"unknown table kind '{name}'; valid: {', '.join([*layouts, 'all'])}")
    return layouts[name]


def condition_labels(extra_file: str | Path | None = None) -> dict[str, str]:
    """condition -> the label the success layouts give it (first one wins)."""
    labels: dict[str, str] = {}
    for layout in all_layouts(extra_file).values():
        for cond, label in layout.columns:
            labels.setdefault(cond, label)
    return labels


def protocol_tag() -> str:
    """"" under sfbench's default protocol, else ``_<name>`` (file-name safe): what the default
    checkpoint and results paths carry, so that two protocols' checkpoints and stores never mix."""
    name = current().name
    if name == get().name:
        return ""
    return "_" + "".join(c if c.isalnum() or c in "-_" else "-" for c in name)


def default_results() -> Path:
    """The results store commands use when no --results is given: ``results/runs``, with the
    protocol's tag under any protocol but the default one."""
    return Path(f"results/runs{protocol_tag()}")


def default_task() -> str:
    """The current protocol's default task (what ``--task`` means when not given)."""
    proto = current()
    if proto.default_task is None:
        raise SfbenchError(f"protocol {proto.name!r} has no default task; give --task")
    return proto.default_task


def default_condition() -> str:
    """The current protocol's in-distribution condition."""
    return current().default_condition


def default_kind() -> str:
    """The table ``sfbench table`` shows when no --kind is given: the protocol's first report
    table, else ``all`` (every condition in the store)."""
    report = current().report
    return report[0][0] if report else "all"


def cli_flag() -> str:
    """``--protocol X `` when this process uses another protocol than sfbench's own (for the
    commands a page says it was generated by), else ""."""
    chosen = os.environ.get(ENV)
    if not chosen or chosen == get().name:
        return ""
    return f"--protocol {chosen} "
