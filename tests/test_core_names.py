"""The core knows no plugin by name and has no import cycle: every task, policy, perturbation,
condition, table and protocol name reaches it through a registry, and the import graph of
``robustbench_sf`` (module-level imports and the ones inside functions) has no cycle."""
import ast
from pathlib import Path

from robustbench_sf.protocol.conditions import builtin_conditions
from robustbench_sf.protocol.definition import builtin_layouts, current, protocols
from robustbench_sf.registry import PERTURBATIONS, POLICIES, TASKS

CORE = Path(__file__).resolve().parents[1] / "robustbench_sf"


def _docstrings(tree) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
        if isinstance(node, (ast.Module, ast.ClassDef)):  # attribute docstrings: a string after an assignment
            for prev, nxt in zip(node.body, node.body[1:]):
                if isinstance(prev, (ast.Assign, ast.AnnAssign)) and isinstance(nxt, ast.Expr) \
                        and isinstance(nxt.value, ast.Constant):
                    ids.add(id(nxt.value))
    return ids


ALLOWED = {  # words of the core's own vocabulary that a plugin happens to share
    ("robustbench_sf/protocol/definition.py", "expert"): "the [protocol] key that names a protocol's expert policy",
    ("robustbench_sf/protocol/table_layouts.py", "latency"): "a table measure (TableLayout.measure)",
    ("robustbench_sf/cli/serve.py", "openpi"): "the --wire value: openpi's protocol, not the openpi adapter",
    ("robustbench_sf/cli/serve.py", "vla-eval"): "the --wire value: vla-eval's protocol, not the vla-eval adapter",
    ("robustbench_sf/run/openpi_wire.py", "openpi"): "the name a foreign openpi server's rows are keyed by",
    ("robustbench_sf/cli/basics.py", "camera"): "the tasks table's column for TaskConfig.camera, not the perturbation",
}


def test_the_core_names_no_plugin():
    names = (set(POLICIES.builtin_names()) | set(TASKS.builtin_names()) | set(PERTURBATIONS.builtin_names())
             | set(builtin_conditions()) | set(builtin_layouts()) | set(protocols().builtin_names()))
    found = []
    for path in sorted(CORE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        skip = _docstrings(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip \
                    and node.value in names \
                    and (str(path.relative_to(CORE.parent)), node.value) not in ALLOWED:
                found.append(f"{path.relative_to(CORE.parent)}:{node.lineno} {node.value!r}")
    assert found == [], "the core names plugins:\n" + "\n".join(found)


def _imports(path: Path, module: str) -> set[str]:
    """robustbench_sf modules ``path`` imports (anywhere in it), as dotted names."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            base = node.module if node.level == 0 else ".".join(module.split(".")[:-node.level] + [node.module])
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}
    return {m for m in out if m.startswith("robustbench_sf")}


def test_the_core_import_graph_has_no_cycle():
    modules = {}
    for path in CORE.rglob("*.py"):
        parts = path.relative_to(CORE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    graph = {m: {i for i in _imports(p, m) if i in modules and i != m} for m, p in modules.items()}
    # a package's __init__ importing its own submodules is how packages are made, not a cycle
    graph = {m: {i for i in deps if not (i.startswith(m + ".") and modules[m].name == "__init__.py")}
             for m, deps in graph.items()}
    state, cycle = {}, []

    def visit(m, stack):
        state[m] = "open"
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                cycle.append(stack[stack.index(n):] + [n] if n in stack else [m, n])
            elif n not in state:
                visit(n, stack + [n])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert cycle == [], "import cycles: " + "; ".join(" -> ".join(c) for c in cycle[:5])


LAYERS = ("util", "store", "protocol", "rollout", "train", "analysis", "run", "tools", "cli")
"""The core's subpackages, lowest first: a module may import its own layer, any lower one, and the
foundation every plugin imports (``api``, ``registry``, ``errors``), never a layer above its own."""
FOUNDATION = ("api", "registry", "errors")


def _layer(module: str) -> int | None:
    """Index of ``module``'s layer (-1 for the foundation), None outside the core's layers."""
    parts = module.split(".")
    if len(parts) < 2 or parts[0] != "robustbench_sf":
        return None
    if parts[1] in FOUNDATION:
        return -1
    return LAYERS.index(parts[1]) if parts[1] in LAYERS else None


def test_every_core_module_sits_in_a_layer_and_imports_no_layer_above_its_own():
    top = sorted(p.stem for p in CORE.glob("*.py") if p.stem not in ("__init__", "__main__"))
    assert top == sorted(FOUNDATION), f"modules at the core's top level outside the foundation: {top}"
    assert sorted(p.name for p in CORE.iterdir() if p.is_dir() and (p / "__init__.py").exists()) == sorted(LAYERS)
    upward = []
    for path in sorted(CORE.rglob("*.py")):
        parts = path.relative_to(CORE.parent).with_suffix("").parts
        module = ".".join(parts)
        own = _layer(module)
        if own is None:
            continue
        for dep in _imports(path, module):
            theirs = _layer(dep)
            if theirs is not None and theirs > own:
                upward.append(f"{module} ({LAYERS[own] if own >= 0 else 'foundation'}) imports {dep}")
    assert upward == [], "imports up the layers:\n" + "\n".join(sorted(set(upward)))


def test_the_default_protocol_is_the_one_sfbench_ships():
    """sfbench ships one protocol that is not a declared variant, and that one is the default."""
    registry = protocols()
    own = [n for n in registry.builtin_names() if registry.get(n).variant_of is None]
    assert own == [current().name]
    assert all(registry.get(registry.get(n).variant_of) for n in registry.builtin_names() if n not in own)


def test_every_core_module_is_in_the_layout_doc():
    """docs/layout.md names every module of the core (its file name under its subpackage)."""
    doc = (CORE.parent / "docs" / "layout.md").read_text()
    missing = [str(p.relative_to(CORE)) for p in sorted(CORE.rglob("*.py"))
               if p.stem not in ("__init__", "__main__") and p.parent.name != "cli" and p.name not in doc]
    assert missing == [], f"modules docs/layout.md does not name: {missing}"
    for layer in LAYERS:
        assert f"  {layer}/" in doc, layer
