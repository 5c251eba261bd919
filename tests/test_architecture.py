"""The import direction of docs/architecture.md: the core imports no bpy and nothing of the Blender
side, and no package imports one of a higher layer. The layers are read from the doc's table."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLENDER_MODULES = ("bpy", "mathutils", "gpu", "bpy_extras", "bmesh", "blf", "aud", "idprop")
EXTENSION_DIRS = ("addon", "blender", "operators", "panels")


def layers() -> dict[str, int]:
    """unit (dotted prefix) -> layer, from the table of docs/architecture.md."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    out = {}
    for line in text.splitlines():
        match = re.match(r"\| (\d+) \| (.*?) \|", line)
        if match:
            for unit in re.findall(r"`([\w.]+)`", match.group(2)):
                out[unit] = int(match.group(1))
    return out


def modules() -> dict[str, Path]:
    """dotted name (from the extension root) -> file, for every module of the extension."""
    out = {"__init__": ROOT / "__init__.py"}
    for folder in EXTENSION_DIRS:
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path) -> list[tuple[int, str]]:
    """(line, imported module as dotted name from the extension root, or a top-level module)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name.split(".") if path.name == "__init__.py" and name != "__init__" else name.split(".")[:-1]
    if name == "__init__":
        package = []
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                out.append((node.lineno, node.module))
                continue
            base = package[: len(package) - (node.level - 1)]
            module = ".".join(base + ([node.module] if node.module else []))
            for a in node.names:
                full = f"{module}.{a.name}" if module else a.name
                out.append((node.lineno, full if full in MODULES else module))
    return out


def unit_of(module: str, table: dict[str, int]) -> str | None:
    best = None
    for unit in table:
        if module == unit or module.startswith(unit + "."):
            if best is None or len(unit) > len(best):
                best = unit
    return best


MODULES = modules()


def violations(table=None, modules=None) -> list[str]:
    table = table or layers()
    modules = modules or MODULES
    out = []
    for name, path in modules.items():
        where = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
        mine = unit_of(name, table)
        for line, imported in imports_of(name, path):
            top = imported.split(".")[0]
            if name.startswith("addon") and (top in BLENDER_MODULES or top in ("blender", "operators", "panels")):
                out.append(f"{where}:{line}: the core imports {imported}")
                continue
            theirs = unit_of(imported, table)
            if theirs is None or mine is None or theirs == mine:
                continue
            if table[theirs] >= table[mine]:
                out.append(f"{where}:{line}: {mine} (layer {table[mine]}) imports {imported} ({theirs}, layer {table[theirs]})")
    return out


def test_every_module_is_in_a_layer():
    table = layers()
    assert table, "docs/architecture.md has no layer table"
    assert [m for m in MODULES if unit_of(m, table) is None and m not in ("addon", "blender")] == []


def test_imports_only_go_down_the_layers():
    assert violations() == []


def test_an_upward_import_or_bpy_in_the_core_is_caught(tmp_path):
    core = tmp_path / "core.py"
    core.write_text("import bpy\nfrom ..review import stereo_check\n")
    fake = {"addon.geometry.core": core}
    found = violations(modules=fake)
    assert any("the core imports bpy" in v for v in found)
    assert any("addon.geometry (layer" in v and "addon.review" in v for v in found)
    blender = tmp_path / "side.py"
    blender.write_text("from ... import operators\n")
    assert violations(modules={"blender.binding.side": blender})


#: packages whose ``__init__`` re-exports lazily: a module-level ``__getattr__`` (and ``__dir__``)
#: that imports the named module on first use, so that importing the package stays cheap
LAZY_RE_EXPORTS = {"addon": "api"}


def test_init_files_of_the_packages_only_re_export():
    for name, path in MODULES.items():
        if path.name != "__init__.py" or name in ("__init__", "operators", "panels"):
            continue
        tree = ast.parse(path.read_text())
        body = [n for n in tree.body if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))]
        logic = [n for n in body if not isinstance(n, (ast.Import, ast.ImportFrom))
                 and not (isinstance(n, ast.Assign) and [t.id for t in n.targets if isinstance(t, ast.Name)] == ["__all__"])
                 and not (name in LAZY_RE_EXPORTS and isinstance(n, ast.FunctionDef) and n.name in ("__getattr__", "__dir__"))]
        assert not logic, f"{path.relative_to(ROOT)} holds more than re-exports"


def test_lazy_re_exports_import_only_their_module():
    """``addon/__init__.py``'s ``__getattr__`` imports ``api`` and nothing else, inside the
    function: importing the package imports none of its modules."""
    for name, module in LAZY_RE_EXPORTS.items():
        tree = ast.parse(MODULES[name].read_text())
        assert not [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))], name
        imported = [(n.level, n.module, [a.name for a in n.names]) for n in ast.walk(tree)
                    if isinstance(n, (ast.Import, ast.ImportFrom))]
        assert imported == [(1, None, [module])], imported


def cycles(modules=None) -> list[list[str]]:
    """Import cycles between the extension's modules (lazy imports count), each as the modules
    around it; a package's ``__init__`` re-exporting its own modules is no cycle of theirs."""
    modules = modules or MODULES
    graph = {}
    for name, path in modules.items():
        graph[name] = sorted({m for _, m in imports_of(name, path)
                              if m in modules and m != name and not name.startswith(m + ".")})
    found, state, stack = [], {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in graph[node]:
            if state.get(nxt) == "open":
                found.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name)
    return found


def test_no_import_cycle():
    assert cycles() == []


def test_an_import_cycle_is_caught(tmp_path):
    (tmp_path / "a.py").write_text("from .b import f\n")
    (tmp_path / "b.py").write_text("def f():\n    from .a import g\n")
    found = cycles({"addon.calibration.a": tmp_path / "a.py", "addon.calibration.b": tmp_path / "b.py"})
    assert found == [["addon.calibration.a", "addon.calibration.b", "addon.calibration.a"]]


def test_the_sdk_is_an_oracle_from_outside():
    """The Spectacular AI SDK (free for non-commercial use) is never part of the extension: no
    module of it imports the SDK, and the SDK's checks (sdk_tests/, in the SDK's venv) use the
    bpy-free core only."""
    sdk = ("spectacularAI", "spectacularAI_native")
    found = [f"{path.relative_to(ROOT)}:{line}: imports {imported}" for name, path in MODULES.items()
             for line, imported in imports_of(name, path) if imported.split(".")[0] in sdk]
    for path in sorted((ROOT / "sdk_tests").rglob("*.py")):
        for line, imported in imports_of("sdk_tests." + path.stem, path):
            top = imported.split(".")[0]
            if top in BLENDER_MODULES or top in ("blender", "operators", "panels", "tests"):
                found.append(f"{path.relative_to(ROOT)}:{line}: imports {imported} (the SDK's venv has no bpy)")
    assert found == []
