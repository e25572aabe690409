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
    """[project].dependencies, plus the `video`, `ray`, `tensorboard`, `peers` and `stream` extras: `mole video`,
    `--executor ray`, `--tensorboard`, bench's torchrl row and `mole stream compare`'s river peers import them
    lazily and say how to install them when they are missing."""
    text = (ROOT / "pyproject.toml").read_text()
    block = text.split("dependencies = [", 1)[1].split("]", 1)[0]
    extras = [text.split(f"\n{name} = [", 1)[1].split("]", 1)[0] for name in ("video", "ray", "tensorboard", "peers", "stream")]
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


BLOCK_EXTRAS = """
import importlib.abc, sys
class _NoExtras(importlib.abc.MetaPathFinder):
    blocked = {"ray", "imageio_ffmpeg", "tensorboard", "polars", "river", "torchrl", "tensordict"}  # the runtime extras (and polars)
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in self.blocked:
            raise ImportError(f"{name} is not installed (blocked: no extras)")
        return None
sys.meta_path.insert(0, _NoExtras())
from mole_cli.cli import main
main(sys.argv[1:])
"""


def _without_extras(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**__import__("os").environ, "MOLE_QUIET": "1", "MOLE_THREADS": "1"}
    return subprocess.run([sys.executable, "-c", BLOCK_EXTRAS, *args], capture_output=True, text=True, cwd=cwd, env=env)


def test_the_cli_works_without_any_extra(tmp_path):
    for args in (["compare", "--help"], ["plot", "--help"], ["video", "--help"]):
        done = _without_extras(*args, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    models = tmp_path / "models"
    done = _without_extras("meta-train", "--env", "point", "--family", "switch", "--preset", "test", "--iterations",
                           "2", "--epochs", "2", "--out", str(models), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    done = _without_extras("compare", "--env", "point", "--schedules", "aba", "--methods", "mole,mbrl", "--seeds", "1",
                           "--steps", "30", "--preset", "test", "--workers", "1", "--prior", str(models / "prior.safetensors"),
                           "--plain", str(models / "mbrl.safetensors"), "--out", str(tmp_path / "cmp"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "cmp" / "results.parquet").exists()
    # an extra that is missing is named, in one line, with how to install it
    done = _without_extras("compare", "--config", str(tmp_path / "cmp"), "--executor", "ray", "--force",
                           cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.strip() == "error: --executor ray needs Ray: pip install 'mole[ray]'"
