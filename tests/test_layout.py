"""The package's architecture: layers whose imports point down, no import cycles, nothing
stray (every import statement of jaxdp/, function-level ones included, read by `ast`)."""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).parent.parent / "jaxdp"

# The pipeline, bottom to top: a module may import its own layer and the layers below.
LAYERS = [
    {"jaxdp.validation", "jaxdp._version"},
    {"jaxdp.model"},
    {"jaxdp.io", "jaxdp.plotting", "jaxdp.batching", "jaxdp.units", "jaxdp.cycle.site"},
    {"jaxdp.integrate"},
    {"jaxdp.planning"},
    {"jaxdp.metrics"},
    {"jaxdp.limits"},
    {"jaxdp.control"},
    {"jaxdp.simulator", "jaxdp.experimental"},
    {"jaxdp.fleet"},
    {"jaxdp.search"},
    {"jaxdp.cycle"},
    {"jaxdp.cli"},
    {"jaxdp.__main__", "jaxdp"},
]


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: pathlib.Path) -> set[str]:
    """The jaxdp modules `path` imports (absolute names; `from x import y` counts x.y where
    y is a module)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "jaxdp"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "jaxdp":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.add(sub if _exists(sub) else target)
    return out


def _exists(module: str) -> bool:
    rel = PACKAGE.parent / module.replace(".", "/")
    return rel.with_suffix(".py").is_file() or (rel / "__init__.py").is_file()


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
GRAPH = {name: _imports(path) - {name} for name, path in MODULES.items()}


def _layer(module: str) -> int:
    best = None
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if module == prefix or module.startswith(prefix + "."):
                if best is None or len(prefix) > best[1]:
                    best = (i, len(prefix))
    assert best is not None, f"{module} is in no layer of tests/test_layout.py"
    return best[0]


def test_every_module_has_a_layer():
    for name in MODULES:
        _layer(name)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_point_down(name):
    own = _layer(name)
    up = sorted(m for m in GRAPH[name] if _layer(m) > own)
    assert not up, f"{name} (layer {own}) imports higher layers: {up}"


def test_no_import_cycles():
    # Package __init__ files re-export their submodules; the edge from a module to its own
    # package's __init__ (made by any relative import) is not a dependency of the design.
    edges = {n: {m for m in deps if not n.startswith(m + ".")} for n, deps in GRAPH.items()}
    seen, stack, cycles = set(), [], []

    def visit(node):
        if node in stack:
            cycles.append(stack[stack.index(node):] + [node])
            return
        if node in seen:
            return
        seen.add(node)
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            visit(nxt)
        stack.pop()

    for node in sorted(edges):
        visit(node)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles[:5])


def test_importing_jaxdp_does_not_import_mujoco():
    import subprocess
    import sys

    code = "import sys, jaxdp, jaxdp.simulator; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=PACKAGE.parent, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_a_missing_simulator_extra_says_how_to_install(monkeypatch):
    import sys

    from jaxdp.simulator import model

    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if MuJoCo were not installed
    with pytest.raises(ImportError, match=r"pip install -e '\.\[sim\]'"):
        model.load_model()
    with pytest.raises(ImportError, match=r"pip install -e '\.\[sim\]'"):
        model.import_mjx()
