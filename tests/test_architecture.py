"""The layout's rules, checked on the source: no import cycle, no import of another module's
private name, ``tasks`` independent of ``mole_cli``, no module over 400 lines, shell-only
``scripts/``, and each planner/step default defined once."""

import ast
import re
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 400


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in ("mole_cli", "tasks"):
        for path in (ROOT / pkg).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = path
    return mods


def _imports(path: Path, mods: dict[str, Path]):
    """(imported module, imported name or None) for every project import in ``path``."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] not in ("mole_cli", "tasks"):
                continue
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                yield (sub, None) if sub in mods else (node.module, alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in ("mole_cli", "tasks"):
                    yield alias.name, None


def _graph():
    mods = _modules()
    graph = defaultdict(set)
    for name, path in mods.items():
        for target, _ in _imports(path, mods):
            if target in mods and target != name:
                graph[name].add(target)
    return mods, graph


def test_no_import_cycle():
    mods, graph = _graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(u, stack):
        state[u] = 1
        for v in sorted(graph[u]):
            # A package's __init__ importing its own submodules is how registration works.
            if v.startswith(u + "."):
                continue
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v, stack + [v])
        state[u] = 2

    for m in sorted(mods):
        if m not in state:
            visit(m, [m])
    assert not cycles, cycles


def test_no_private_names_imported_across_modules():
    mods = _modules()
    bad = [f"{path.relative_to(ROOT)} imports {target}.{name}"
           for path in mods.values() for target, name in _imports(path, mods)
           if name and name.startswith("_") and name != "__version__"]
    assert not bad, bad


def test_tasks_depends_on_nothing_in_mole_cli():
    mods = _modules()
    bad = [str(p.relative_to(ROOT)) for n, p in mods.items() if n.startswith("tasks")
           for target, _ in _imports(p, mods) if target.startswith("mole_cli")]
    assert not bad, bad


def test_modules_stay_short_and_scripts_are_shell_only():
    long = [f"{p.relative_to(ROOT)}: {n}" for p in _modules().values()
            if (n := len(p.read_text().splitlines())) > MAX_LINES]
    assert not long, long
    assert not list((ROOT / "scripts").glob("*.py"))


def test_stages_import_no_other_stage_but_the_one_they_are_built_on():
    mods, graph = _graph()
    stages = {"collect", "metatrain", "trial", "compare", "bench"}
    allowed = {("compare", "trial"), ("bench", "compare")}  # a sweep runs trials; bench times sweeps
    bad = [(a, b) for a in graph for b in graph[a]
           if a.startswith("mole_cli.stages.") and b.startswith("mole_cli.stages.")
           and a.rsplit(".", 1)[1] in stages and b.rsplit(".", 1)[1] in stages
           and (a.rsplit(".", 1)[1], b.rsplit(".", 1)[1]) not in allowed]
    assert not bad, bad


def test_planner_and_step_defaults_are_defined_once():
    text = "\n".join(p.read_text() for p in _modules().values())
    assert len(re.findall(r"\bn_candidates(: int)? ?= ?1000\b", text)) == 1
    assert len(re.findall(r"\bhorizon(: int)? ?= ?10\b", text)) == 1
    assert len(re.findall(r"(lr|LR)(: \w+)? ?= ?0\.01\b", text)) == 1
