"""Model files (docs/FORMATS.md 5): weights + normaliser as ``.safetensors``, no pickle.

Tensors: the params under their own names (``l0.weight``, ...) and the normaliser under
``normaliser.<name>``. String metadata: ``format`` (``mole.dynamics_model``), ``schema_version``,
``created_by``, ``architecture`` (ModelConfig as JSON), ``tensors_sha256`` (a digest of every
tensor, so corruption anywhere is caught), and the caller's keys, at least ``env`` and
``family`` (by convention also ``training_config``, the resolved config as JSON).

Files are written atomically (temp file in the same folder, fsync, rename), and every problem on
loading is a one-line MoleError naming the file.
"""

from __future__ import annotations

import hashlib
import json
import struct
from pathlib import Path

import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import Tensor

from mole_cli import __version__
from mole_cli.errors import MoleError
from mole_cli.learning.functional import Params
from mole_cli.learning.model import DynamicsModel, ModelConfig, Normaliser
from mole_cli.runtime import atomic_write_bytes
from tasks.base import PAPER_HEIGHTS
from tasks.schedule import PAPER_TRAIN_SET

FORMAT = "mole.dynamics_model"
SCHEMA_VERSION = "1"
REQUIRED_META = ("env", "family")
_OWN_META = ("format", "schema_version", "created_by", "architecture", "tensors_sha256")
_NORM_PREFIX = "normaliser."


def _tensors_digest(tensors: dict[str, Tensor]) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name]
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())  # any dtype
    return h.hexdigest()


def save_model(path: str | Path, params: Params, model: DynamicsModel, meta: dict[str, str]) -> Path:
    """Write ``params`` and ``model`` (config + normaliser) to ``path``; returns the path."""
    path = Path(path)
    for key in REQUIRED_META:
        if key not in meta:
            raise MoleError(f"model metadata needs {', '.join(REQUIRED_META)}; {key!r} is missing")
    bad = [k for k, v in meta.items() if not isinstance(k, str) or not isinstance(v, str)]
    if bad:
        raise MoleError(f"model metadata values must be strings; not so for {', '.join(map(str, bad))}")
    clash = [k for k in meta if k in _OWN_META]
    if clash:
        raise MoleError(f"model metadata keys {', '.join(clash)} are written by mole itself")
    expected = model.config.param_shapes()
    if set(params) != set(expected) or any(tuple(params[k].shape) != s for k, s in expected.items()):
        raise MoleError("params do not match the model's architecture; refusing to save")
    tensors = {k: v.detach().to("cpu", torch.float32).contiguous() for k, v in params.items()}
    tensors |= {_NORM_PREFIX + k: v.detach().to("cpu", torch.float32).contiguous()
                for k, v in model.normaliser.tensors().items()}
    header = dict(meta) | {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "created_by": f"mole {__version__}",
        "architecture": json.dumps(model.config.to_dict(), sort_keys=True),
        "tensors_sha256": _tensors_digest(tensors),
    }
    blob = _canonical(st_save(tensors, metadata=header))
    return atomic_write_bytes(path, blob)


def _canonical(blob: bytes) -> bytes:
    """The same file with its JSON header's keys sorted: safetensors writes metadata in hash
    order, and the same model should give the same bytes (its digest names it in run files)."""
    (n,) = struct.unpack("<Q", blob[:8])
    header = json.dumps(json.loads(blob[8:8 + n]), sort_keys=True, separators=(",", ":")).encode()
    header += b" " * (-len(header) % 8)  # safetensors pads the header to 8 bytes with spaces
    return struct.pack("<Q", len(header)) + header + blob[8 + n:]


def _read_header_metadata(blob: bytes) -> dict:
    """The ``__metadata__`` of a safetensors blob (8-byte little-endian length + JSON header)."""
    if len(blob) < 8:
        raise ValueError("shorter than a safetensors header")
    (n,) = struct.unpack("<Q", blob[:8])
    if n > len(blob) - 8:
        raise ValueError("header runs past the end of the file (truncated?)")
    header = json.loads(blob[8:8 + n])
    if not isinstance(header, dict):
        raise ValueError("header is not a JSON object")
    meta = header.get("__metadata__") or {}
    if not isinstance(meta, dict):
        raise ValueError("__metadata__ is not a JSON object")
    return meta


def load_model(path: str | Path, expect_env: str | None = None, expect_family: str | None = None,
               expect_obs_dim: int | None = None, expect_action_dim: int | None = None,
               device: torch.device | str = "cpu") -> tuple[Params, DynamicsModel, dict[str, str]]:
    """Read and check a model file; returns (params, model, metadata), tensors on ``device``."""
    path = Path(path)
    if path.is_dir():
        raise MoleError(f"model file {path} is a directory; give a .safetensors file inside it "
                        "(e.g. prior.safetensors or mbrl.safetensors)")
    if not path.is_file():
        raise MoleError(f"model file {path} does not exist")
    blob = path.read_bytes()
    if not blob:
        raise MoleError(f"model file {path} is empty")
    try:
        meta = _read_header_metadata(blob)
        tensors = st_load(blob)
    except Exception as exc:  # safetensors raises its own error types for every malformed file
        raise MoleError(f"model file {path} is not a readable .safetensors file "
                        f"(truncated or corrupted?): {' '.join(str(exc).split())}") from None
    if meta.get("format") != FORMAT:
        raise MoleError(f"model file {path} is not a mole model (format {meta.get('format')!r}, "
                        f"expected {FORMAT!r})")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise MoleError(f"model file {path} has schema version {meta.get('schema_version')!r}; "
                        f"this mole reads {SCHEMA_VERSION!r}")
    missing = [k for k in (*_OWN_META, *REQUIRED_META) if not isinstance(meta.get(k), str)]
    if missing:
        raise MoleError(f"model file {path} lacks metadata {', '.join(missing)}")
    if _tensors_digest(tensors) != meta["tensors_sha256"]:
        raise MoleError(f"model file {path} is corrupted: its tensors do not match their recorded digest")
    try:
        arch = json.loads(meta["architecture"])
        config = ModelConfig.from_dict(arch)
    except (ValueError, TypeError, KeyError, AttributeError, MoleError) as exc:
        raise MoleError(f"model file {path} has an invalid architecture record: "
                        f"{' '.join(str(exc).split())}") from None

    for what, expected, found in (("env", expect_env, meta["env"]), ("family", expect_family, meta["family"]),
                                  ("obs dim", expect_obs_dim, config.obs_dim),
                                  ("action dim", expect_action_dim, config.action_dim)):
        if expected is not None and expected != found:
            raise MoleError(f"model file {path} is for {what} {found!r}, expected {expected!r}")

    shapes = config.param_shapes() | {_NORM_PREFIX + k: (config.in_dim,) for k in ("in_mean", "in_std")} \
        | {_NORM_PREFIX + k: (config.obs_dim,) for k in ("out_mean", "out_std")}
    if set(tensors) != set(shapes):
        raise MoleError(f"model file {path} holds tensors {sorted(tensors)}, expected {sorted(shapes)}")
    for name, shape in shapes.items():
        t = tensors[name]
        if tuple(t.shape) != shape or t.dtype != torch.float32:
            raise MoleError(f"model file {path}: tensor {name} is {t.dtype} {tuple(t.shape)}, "
                            f"expected float32 {shape}")
        if not bool(torch.isfinite(t).all()):
            raise MoleError(f"model file {path}: tensor {name} holds non-finite values")
    norm = Normaliser(**{k: tensors[_NORM_PREFIX + k].to(device) for k in Normaliser.TENSOR_NAMES})
    if bool((norm.in_std <= 0).any()) or bool((norm.out_std <= 0).any()):
        raise MoleError(f"model file {path}: normaliser std must be positive")
    params = {k: tensors[k].to(device) for k in config.param_shapes()}
    return params, DynamicsModel(config, norm), dict(meta)


def user_metadata(meta: dict[str, str]) -> dict[str, str]:
    """A loaded file's metadata less the keys ``save_model`` writes itself: what to pass back to
    ``save_model`` to rewrite the same model with changed metadata."""
    return {k: v for k, v in meta.items() if k not in _OWN_META}


#: Metadata key of a learned inner step: JSON {parameter name: step size} (floats round-trip exactly).
LEARNED_STEP_KEY = "inner_lr_per_tensor"
#: The paper's values, for model files that record none (written before these were recorded).
_PAPER_SETTINGS = {"inner_lr": 0.01, "k": 16, "m": 16}


def training_settings(meta: dict[str, str]) -> dict:
    """What a model file says it was trained with: ``inner_lr`` (η), ``k``, ``m`` and, where
    recorded, ``control_dt``, ``score``, ``planner`` (the collection planner), ``train_set`` (the
    family's training distribution) and ``heights`` (what the observed heights were measured from).
    Files that predate a key give the paper's value (``control_dt`` and ``score``: None, unknown;
    ``planner``: random shooting, the only one there was; ``heights``: the world's)."""
    try:
        cfg = json.loads(meta.get("training_config", "{}") or "{}")
    except ValueError:
        cfg = {}
    out = {key: cfg.get(key, default) for key, default in _PAPER_SETTINGS.items()}
    out["control_dt"] = cfg.get("control_dt")
    out["score"] = cfg.get("score")
    out["planner"] = cfg.get("planner", "rs")
    out["train_set"] = cfg.get("train_set", PAPER_TRAIN_SET)
    out["heights"] = cfg.get("heights", PAPER_HEIGHTS)
    out["inner_lr"], out["k"], out["m"] = float(out["inner_lr"]), int(out["k"]), int(out["m"])
    if LEARNED_STEP_KEY in meta:  # a learned per-tensor step replaces the scalar η
        try:
            out["inner_lr"] = {str(k): float(v) for k, v in json.loads(meta[LEARNED_STEP_KEY]).items()}
        except (ValueError, AttributeError, TypeError):
            raise MoleError(f"model metadata {LEARNED_STEP_KEY} is not a JSON object of step sizes") from None
    return out


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes, hex (recorded in run metadata as the prior's identity)."""
    path = Path(path)
    h = hashlib.sha256()
    try:
        with path.open("rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    except OSError as exc:
        raise MoleError(f"cannot read {path}: {exc.strerror or exc}") from None
    return h.hexdigest()


def check_control_rate(trained: dict, control_dt: float, path: Path | str) -> None:
    """Refuse a model file trained at another control step than the task's ``control_dt``."""
    if trained["control_dt"] is None:
        raise MoleError(f"model file {path} records no control rate: it predates the 100 Hz tasks (whole-body "
                        f"centre of mass, servo crawler) and does not fit them; retrain it with mole meta-train")
    if abs(trained["control_dt"] - control_dt) > 1e-9:
        raise MoleError(f"model file {path} was trained at a control step of {trained['control_dt']} s, "
                        f"the task now runs at {control_dt} s; retrain it (mole meta-train) for this rate")

