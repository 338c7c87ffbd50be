"""The layers of the tree, enforced: every import, at module level or in a function, points down.

Each folder is one layer; LAYERS lists what each may import. A cycle is impossible across layers by
construction and is checked inside each one. The no-ROS layers are also imported in a fresh
interpreter, which must not load rclpy.
"""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("pam_joint_msgs_py", "pam_joint_control", "pam_joint_sim")

# Layer of each module prefix (the longest prefix wins) and the layers it may import.
LAYER_OF_PREFIX = {
    "pam_joint_msgs_py": "contract",
    "pam_joint_control": "root",
    "pam_joint_control.core": "core",
    "pam_joint_control.schema": "schema",
    "pam_joint_sim": "sim",
    "pam_joint_control.tooling": "tooling",
    "pam_joint_control.ros": "ros",
    "pam_joint_control.analysis": "analysis",
    "pam_joint_control.nodes": "nodes",
    "pam_joint_control.graph": "graph",
    "pam_joint_control.experiments": "experiments",
    "pam_joint_control.bench": "bench",
}
_BELOW_NODES = {"contract", "core", "schema", "sim", "ros"}
LAYERS = {
    "root": set(),
    "contract": set(),
    "core": set(),
    "schema": {"core"},
    "sim": {"core", "schema"},
    "tooling": {"contract", "core", "schema", "sim"},
    "ros": {"contract", "core", "schema"},
    "analysis": {"contract", "core", "schema"},
    "nodes": _BELOW_NODES,
    "graph": _BELOW_NODES | {"tooling", "analysis", "nodes"},
    "experiments": _BELOW_NODES | {"tooling", "analysis", "nodes", "graph"},
    "bench": _BELOW_NODES | {"tooling", "analysis", "nodes", "graph"},
}
WITHOUT_ROS = ("core", "schema", "sim", "tooling", "analysis")


def layer_of(module: str) -> str:
    prefixes = [p for p in LAYER_OF_PREFIX if module == p or module.startswith(p + ".")]
    return LAYER_OF_PREFIX[max(prefixes, key=len)]


def project_modules(root: Path) -> dict:
    """Dotted module name -> source file, for every module of the three packages under ``root``."""
    modules = {}
    for package in PACKAGES:
        for path in (root / package).rglob("*.py"):
            name = ".".join(path.relative_to(root).with_suffix("").parts)
            modules[name.removesuffix(".__init__")] = path
    return modules


def imports_of(module: str, path: Path, modules: dict) -> set:
    """Return the project modules ``module`` imports anywhere in its source, functions included."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


def layer_violations(root: Path) -> list:
    """List 'importer -> imported (layer -> layer)' for every import that does not point down."""
    modules = project_modules(root)
    problems = []
    for module, path in sorted(modules.items()):
        for imported in sorted(imports_of(module, path, modules)):
            mine, theirs = layer_of(module), layer_of(imported)
            if theirs != mine and theirs not in LAYERS[mine] and not module.endswith("__init__"):
                problems.append(f"{module} -> {imported} ({mine} -> {theirs})")
    return problems


def import_cycles(root: Path) -> list:
    """Return the strongly connected sets of more than one module (Tarjan's algorithm).

    Imports in functions count too.
    """
    modules = project_modules(root)
    edges = {m: imports_of(m, p, modules) for m, p in modules.items()}
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(vertex):
        index[vertex] = low[vertex] = len(index)
        stack.append(vertex)
        on_stack.add(vertex)
        for successor in edges[vertex]:
            if successor not in index:
                visit(successor)
                low[vertex] = min(low[vertex], low[successor])
            elif successor in on_stack:
                low[vertex] = min(low[vertex], index[successor])
        if low[vertex] == index[vertex]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == vertex:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for vertex in sorted(edges):
        if vertex not in index:
            visit(vertex)
    return cycles


def test_every_module_belongs_to_a_declared_layer():
    for module in project_modules(ROOT):
        assert layer_of(module) in LAYERS, module
    # Every subfolder is a layer of its own, named in LAYER_OF_PREFIX (a new folder must be
    # placed).
    for package in PACKAGES:
        for folder in (ROOT / package).iterdir():
            if folder.is_dir() and (folder / "__init__.py").is_file():
                assert f"{package}.{folder.name}" in LAYER_OF_PREFIX, folder


def test_imports_point_down_only():
    assert layer_violations(ROOT) == []


def test_no_import_cycle():
    assert import_cycles(ROOT) == []


def test_a_planted_upward_import_is_caught(tmp_path):
    """The check sees an import inside a function, the kind that made the old cycle."""
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    muscle = tmp_path / "pam_joint_control" / "core" / "muscle.py"
    muscle.write_text(
        muscle.read_text() + "\n\ndef _planted():\n"
        "    from pam_joint_control.graph.bringup import GraphSpec\n"
    )
    assert layer_violations(tmp_path) == [
        "pam_joint_control.core.muscle -> pam_joint_control.graph.bringup (core -> graph)"
    ]
    assert import_cycles(tmp_path) != []


@pytest.mark.parametrize("layer", WITHOUT_ROS)
def test_layers_without_ros_do_not_load_rclpy(layer):
    modules = sorted(m for m in project_modules(ROOT) if layer_of(m) == layer)
    probe = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy'))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"
