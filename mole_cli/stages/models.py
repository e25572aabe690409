"""Which model files and model sizes a stage uses: the shipped models, and a task's network inputs."""

from __future__ import annotations

from pathlib import Path

from mole_cli.errors import MoleError
from mole_cli.learning.model import ModelConfig

PRIORS_DIR = Path(__file__).resolve().parent.parent / "priors"


def shipped_model(env: str, family: str, kind: str) -> Path:
    """The model that ships with the package for env-family (``kind``: prior or mbrl)."""
    path = PRIORS_DIR / f"{env}-{family}" / f"{kind}.safetensors"
    if not path.exists():
        shipped = sorted(p.name for p in PRIORS_DIR.iterdir() if p.is_dir()) if PRIORS_DIR.exists() else []
        raise MoleError(f"no shipped {kind} model for {env}-{family} (shipped: {', '.join(shipped) or 'none'}); "
                        f"train one with `mole meta-train --env {env} --family {family}` and pass it with "
                        f"--{'prior' if kind == 'prior' else 'plain'} FILE")
    return path


def model_config_for(env, hidden: tuple[int, ...]) -> ModelConfig:
    """Network inputs: every observation column except absolute positions and constants, by name."""
    dropped = set(env.position_columns) | set(getattr(env, "constant_columns", ()))
    keep = tuple(i for i, n in enumerate(env.obs_names) if n not in dropped)
    return ModelConfig(env.observation_space.shape[0], env.action_space.shape[0], tuple(hidden), keep)
