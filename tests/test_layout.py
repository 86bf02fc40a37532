"""The host package's layers (host/mousepose/README.md): which package may import which.

Read from the source (every ``import`` and ``from ... import``, at any depth, lazy ones
included), so a rule is broken the moment someone writes the import, not when it runs.
"""

import ast
from pathlib import Path

import mousepose

PKG = Path(mousepose.__file__).parent

# package -> the mousepose packages it may import (besides itself and the leaf modules
# errors and __init__). Top-level modules (cli, demo, __main__) may import anything.
ALLOWED = {
    "pose": set(),
    "protocol": {"pose"},
    "kinesim": {"pose"},
    "io": {"pose", "protocol"},
    "device": {"protocol"},
    "firmware": {"device"},  # flash reads the flashed board's INFO to verify the upload
    "ros2": {"pose"},
    "vrig": {"firmware", "kinesim", "pose", "protocol", "io", "device"},
    "daemon": {"device", "io", "pose", "protocol", "ros2"},
    "bringup": {"device", "io", "pose", "protocol"},
    "bench": {"pose", "protocol", "kinesim", "io", "vrig", "firmware"},
    "commands": {"pose", "protocol", "kinesim", "io", "device", "firmware", "ros2", "vrig",
                 "daemon", "bringup"},
}
LEAVES = {"errors", "validate", "__init__", "__version__"}  # stdlib only (checked below)


def _imports(path: Path) -> set[str]:
    """The mousepose packages (first component below mousepose) that ``path`` imports."""
    rel = path.relative_to(PKG).with_suffix("").parts
    pkg = list(rel[:-1])   # the package a relative import starts from
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - (node.level - 1)]
                target = base + (node.module.split(".") if node.module else [])
                if not target:   # "from . import x" at the top: x is the package
                    target = [a.name for a in node.names]
                    found.update(target)
                    continue
            elif node.module and node.module.split(".")[0] == "mousepose":
                target = node.module.split(".")[1:]
            else:
                continue
            if not target:
                found.update(a.name for a in node.names)
            else:
                found.add(target[0])
        elif isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == "mousepose" and len(parts) > 1:
                    found.add(parts[1])
    return found


def test_every_package_imports_only_the_layers_below_it():
    broken = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).parts
        if len(rel) == 1:
            continue   # cli, demo, __main__: the top
        owner = rel[0]
        assert owner in ALLOWED, f"new package {owner}: give it a row in ALLOWED and the README"
        for dep in _imports(path) - LEAVES - {owner}:
            if dep not in ALLOWED[owner]:
                broken.append(f"{path.relative_to(PKG)} imports mousepose.{dep}")
    assert broken == []


def test_nothing_below_commands_imports_commands():
    users = [str(p.relative_to(PKG)) for p in PKG.rglob("*.py")
             if "commands" in _imports(p) and p.relative_to(PKG).parts[0] != "commands"
             and p.name != "cli.py"]
    assert users == []


def test_the_rule_table_is_the_readme_table():
    text = (PKG / "README.md").read_text()
    for owner, deps in ALLOWED.items():
        row = next((ln for ln in text.splitlines() if ln.startswith(f"| `{owner}/`")), None)
        assert row is not None, f"README has no row for {owner}/"
        cell = row.split("|")[3]
        named = {w.strip(" `/") for w in cell.split(",") if w.strip(" `/-")}
        assert named == deps, f"README row of {owner}/ says {sorted(named)}, the rule {sorted(deps)}"


def test_the_leaf_modules_import_no_mousepose_package():
    for leaf in ("errors", "validate"):
        assert _imports(PKG / f"{leaf}.py") == set(), leaf
