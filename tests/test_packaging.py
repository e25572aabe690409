"""The package declares what it imports, and answers --version and python -m."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from importlib.metadata import packages_distributions
from pathlib import Path

import mole_cli

ROOT = Path(__file__).resolve().parent.parent


def _names(block: str) -> set[str]:
    return {re.split(r"[<>=!~\[ ]", item.strip().strip('",'))[0].lower()
            for item in re.split(r"[\n,]", block) if item.strip().startswith('"')}


def _declared() -> set[str]:
    """[project].dependencies, plus the `video`, `ray` and `tensorboard` extras: `mole video`, `--executor ray` and `--tensorboard`
    import them lazily and say how to install them when they are missing."""
    text = (ROOT / "pyproject.toml").read_text()
    block = text.split("dependencies = [", 1)[1].split("]", 1)[0]
    extras = [text.split(f"\n{name} = [", 1)[1].split("]", 1)[0] for name in ("video", "ray", "tensorboard")]
    return _names(block).union(*map(_names, extras))


def _imported_top_level() -> set[str]:
    names = set()
    for folder in ("mole_cli", "tasks"):
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    names |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split(".")[0])
    return names


def test_every_third_party_import_is_a_declared_dependency():
    dists = packages_distributions()
    third_party = {n for n in _imported_top_level() if n in dists and n not in ("mole_cli", "tasks")}
    declared = _declared()
    # a module may come from several distributions (mujoco, mujoco-studio): one of them must be declared
    missing = sorted(n for n in third_party if not {d.lower() for d in dists[n]} & declared)
    assert not missing, f"imported but no distribution of them in [project].dependencies: {missing}"
    assert "pandas" in declared  # compare and plots read tables with it


def test_version_flag_and_module_entry_point():
    out = subprocess.run([sys.executable, "-m", "mole_cli", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"mole {mole_cli.__version__}"
    helped = subprocess.run([sys.executable, "-m", "mole_cli", "--help"], capture_output=True, text=True, check=True)
    assert "meta-train" in helped.stdout and "trial" in helped.stdout
