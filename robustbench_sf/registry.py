"""One registry per plugin kind, filled by decorators and by Python entry points.

Built-in plugins are declared as entry points in ``pyproject.toml`` exactly like
third-party ones, so the core never imports a task, policy or perturbation by name.

Example:
    >>> from robustbench_sf.registry import TASKS
    >>> @TASKS.register("my_task")
    ... class MyTask: ...
    >>> TASKS.get("my_task") is MyTask
    True
"""
from __future__ import annotations

from importlib import import_module
from importlib.metadata import entry_points
from typing import Any, Callable, TypeVar

from robustbench_sf.errors import SfbenchError

T = TypeVar("T")


class Registry:
    """Name -> plugin object. Entry points in group ``sfbench.<kind>s`` load lazily on first lookup."""

    def __init__(self, kind: str, group: str | None = None, base: Callable[[], type] | None = None):
        self.kind = kind
        self.base = base  # () -> the class an imported module:Class must subclass (lazy import)
        self.group = group or f"sfbench.{kind}s"
        self._items: dict[str, Any] = {}
        self._imported: dict[str, Any] = {}  # module:Attr paths the user typed: used, never listed
        self._entry_points: dict[str, Any] | None = None
        self.load_errors: dict[str, str] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: register ``obj`` under ``name`` and return it unchanged."""

        def deco(obj: T) -> T:
            self._check_name(name, obj)
            existing = self._items.get(name)
            if existing is not None and existing is not obj:
                raise SfbenchError(
                    f"{self.kind} name clash: '{name}' is already {_qualname(existing)}, "
                    f"cannot also be {_qualname(obj)}"
                )
            self._items[name] = obj
            return obj

        return deco

    def _check_name(self, name: str, obj: Any) -> None:
        """A class that says its own ``name`` must be registered (by decorator or entry point) under
        that name: the three places a built-in's name is written agree, and a plugin can never pass
        for another (a perturbation registered as 'shadow' whose class says 'translation')."""
        own = getattr(obj, "__dict__", {}).get("name") if isinstance(obj, type) else None
        if isinstance(own, str) and own != name:
            raise SfbenchError(f"{self.kind} {_qualname(obj)} says name = {own!r} but is registered as {name!r}; "
                               "make them the same")

    def _discover(self) -> dict[str, Any]:
        """name -> entry point; a name that two distributions both provide maps to the list of them."""
        if self._entry_points is None:
            found: dict[str, list] = {}
            for ep in entry_points(group=self.group):
                if all(other.value != ep.value for other in found.get(ep.name, [])):
                    found.setdefault(ep.name, []).append(ep)
            self._entry_points = {n: eps[0] if len(eps) == 1 else eps for n, eps in found.items()}
        return self._entry_points

    def names(self) -> list[str]:
        """Every registered or discoverable name, sorted."""
        return sorted(set(self._items) | set(self._discover()))

    def builtin_names(self) -> list[str]:
        """The names sfbench itself ships (its own entry points and decorators), sorted; an installed
        plugin package's names are left out (``reproduce --all-tasks`` runs the paper's tasks)."""
        own = {name for name, ep in self._discover().items()
               if any(e.dist is not None and e.dist.name == "sfbench" for e in (ep if isinstance(ep, list) else [ep]))}
        own |= {name for name, obj in self._items.items()
                if getattr(obj, "__module__", "").startswith("robustbench_sf.")}
        return sorted(own)

    def get(self, name: str, allow_import: bool = False) -> Any:
        """The plugin registered as ``name``; a one-line SfbenchError listing valid names if unknown.

        ``allow_import``: also accept ``package.module:Class`` and import it. Only for names the user
        typed (``--policy pkg.mod:Class``); a name read from a file (checkpoint header, results
        record, TOML) resolves through the registry only, so a file can never make sfbench import."""
        if name in self._items:
            return self._items[name]
        ep = self._discover().get(name)
        if ep is None and ":" in name and allow_import:
            if name not in self._imported:
                self._imported[name] = self._import_path(name)
            return self._imported[name]
        if ep is None:
            raise SfbenchError(f"unknown {self.kind} '{name}'; valid: {', '.join(self.names()) or '(none)'}")
        if isinstance(ep, list):
            who = " and ".join(f"{e.value} ({e.dist.name if e.dist else '?'})" for e in ep)
            self.load_errors[name] = f"name clash: provided by {who}"
            raise SfbenchError(f"{self.kind} name clash: '{name}' is provided by {who}")
        try:
            obj = ep.load()
        except Exception as exc:  # a broken plugin is reported by name, in one line
            self.load_errors[name] = f"{type(exc).__name__}: {exc}"
            raise SfbenchError(f"{self.kind} plugin '{name}' ({ep.value}) failed to load: {exc}") from exc
        self._check_name(name, obj)
        self._items.setdefault(name, obj)
        return self._items[name]

    def _import_path(self, path: str) -> Any:
        """'package.module:Attr' -> that object (a plugin used without registering it)."""
        module, _, attr = path.partition(":")
        try:
            obj = getattr(import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise SfbenchError(f"{self.kind} '{path}' could not be imported: {exc}") from exc
        if self.base is not None and not (isinstance(obj, type) and issubclass(obj, self.base())):
            raise SfbenchError(f"{self.kind} '{path}' is not a {self.base().__name__} subclass")
        return obj

    def items(self) -> list[tuple[str, Any]]:
        """(name, plugin) for every plugin that loads; broken ones are kept in ``load_errors``."""
        out = []
        for name in self.names():
            try:
                out.append((name, self.get(name)))
            except SfbenchError:
                continue
        return out


def entry_point_tables(group: str, what: str) -> dict:
    """The merged dicts (name -> object) that entry points in ``group`` point to (conditions,
    table layouts); a table that fails to load is a one-line error naming it (``what``)."""
    out: dict = {}
    for ep in entry_points(group=group):
        try:
            out.update(ep.load())
        except Exception as exc:
            raise SfbenchError(f"{what} '{ep.name}' ({ep.value}) failed to load: {exc}") from exc
    return out


def _qualname(obj: Any) -> str:
    """``module.Class (the file it is in)``: the import path and the path a reader can open (the
    built-in plugin folders install under another name than their folder's)."""
    import inspect
    import os

    name = f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', repr(obj))}"
    try:
        path = inspect.getsourcefile(obj)
    except TypeError:
        return name
    if not path:
        return name
    try:
        path = os.path.relpath(path)
    except ValueError:
        pass
    return f"{name} ({path})"


def _policy_base() -> type:
    from robustbench_sf.api import Policy
    return Policy


def _perturbation_base() -> type:
    from robustbench_sf.api import Perturbation
    return Perturbation


TASKS = Registry("task")
PERTURBATIONS = Registry("perturbation", base=_perturbation_base)
POLICIES = Registry("policy", group="sfbench.policies", base=_policy_base)
PROTOCOLS = Registry("protocol", group="sfbench.protocols")  # robustbench_sf.protocol.definition.Protocol objects
