"""Model files (mole_cli.io.checkpoint): round trip, validation, and one-line errors naming the file."""

from __future__ import annotations

import hashlib
import json
import struct

import pytest
import torch
from safetensors.torch import save as st_save

from mole_cli.errors import MoleError
from mole_cli.io.checkpoint import file_digest, load_model, save_model
from mole_cli.learning.model import DynamicsModel, ModelConfig, Normaliser, init_params
from mole_cli.learning.transitions import Transitions

META = {"env": "cheetah", "family": "malfunction", "training_config": json.dumps({"seed": 0})}


@pytest.fixture()
def saved(tmp_path):
    g = torch.Generator().manual_seed(0)
    data = Transitions(torch.randn(64, 6, generator=g) * 3 + 1, torch.rand(64, 2, generator=g),
                       torch.randn(64, 6, generator=g))
    cfg = ModelConfig(obs_dim=6, action_dim=2, hidden_sizes=(16, 8), input_keep=(1, 2, 4, 5), sigma2=0.5)
    model = DynamicsModel(cfg, Normaliser.fit(data, cfg))
    params = init_params(cfg, g)
    path = save_model(tmp_path / "models" / "prior.safetensors", params, model, META)
    return path, params, model, data


def _one_line_error(path, match: str | None = None, **expect) -> str:
    with pytest.raises(MoleError) as err:
        load_model(path, **expect)
    msg = str(err.value)
    assert str(path) in msg and "\n" not in msg
    if match is not None:
        assert match in msg, msg
    return msg


def test_round_trip_gives_identical_predictions_and_metadata(saved):
    path, params, model, data = saved
    params2, model2, meta = load_model(path, expect_env="cheetah", expect_family="malfunction",
                                       expect_obs_dim=6, expect_action_dim=2)
    assert model2.config == model.config
    assert torch.equal(model.predict(params, data.obs, data.action), model2.predict(params2, data.obs, data.action))
    assert all(torch.equal(params[k], params2[k]) for k in params)
    assert meta["env"] == "cheetah" and json.loads(meta["training_config"]) == {"seed": 0}
    assert json.loads(meta["architecture"])["hidden_sizes"] == [16, 8]
    assert meta["schema_version"] == "1" and meta["created_by"].startswith("mole ")
    assert not list(path.parent.glob(".*tmp"))


def test_saving_again_replaces_the_file_and_digest_tracks_content(saved):
    path, params, model, _ = saved
    d1 = file_digest(path)
    assert d1 == hashlib.sha256(path.read_bytes()).hexdigest()
    save_model(path, params, model, META)
    assert file_digest(path) == d1  # deterministic bytes for the same content
    save_model(path, {k: v + 1 for k, v in params.items()}, model, META)
    assert file_digest(path) != d1
    with pytest.raises(MoleError, match="nope"):
        file_digest(path.parent / "nope")


def test_save_rejects_bad_metadata_and_mismatched_params(saved, tmp_path):
    path, params, model, _ = saved
    with pytest.raises(MoleError, match="family"):
        save_model(tmp_path / "x.safetensors", params, model, {"env": "cheetah"})
    with pytest.raises(MoleError, match="strings"):
        save_model(tmp_path / "x.safetensors", params, model, {**META, "seed": 3})
    with pytest.raises(MoleError, match="architecture"):
        save_model(tmp_path / "x.safetensors", params, model, {**META, "architecture": "{}"})
    with pytest.raises(MoleError):
        save_model(tmp_path / "x.safetensors", {k: v for k, v in params.items() if k != "l0.bias"}, model, META)


@pytest.mark.parametrize("expect, found", [
    (dict(expect_env="ant"), "'cheetah'"),
    (dict(expect_family="terrain"), "'malfunction'"),
    (dict(expect_obs_dim=21), "6"),
    (dict(expect_action_dim=6), "2"),
])
def test_wrong_env_family_or_dims_is_a_one_line_error(saved, expect, found):
    path = saved[0]
    msg = _one_line_error(path, **expect)
    assert found in msg and repr(next(iter(expect.values()))) in msg  # says what was found and expected


def test_missing_empty_truncated_and_corrupted_files(saved, tmp_path):
    path = saved[0]
    blob = path.read_bytes()
    _one_line_error(tmp_path / "missing.safetensors", "does not exist")
    (tmp_path / "empty.safetensors").write_bytes(b"")
    _one_line_error(tmp_path / "empty.safetensors", "empty")
    for cut in (4, 100, len(blob) - 10):
        p = tmp_path / f"cut{cut}.safetensors"
        p.write_bytes(blob[:cut])
        _one_line_error(p)
    p = tmp_path / "garbage.safetensors"
    p.write_bytes(b"\xff" * 300)
    _one_line_error(p)
    # flip one byte in the tensor data: the header still parses, the digest catches it
    flipped = bytearray(blob)
    flipped[-5] ^= 0x01
    p = tmp_path / "flipped.safetensors"
    p.write_bytes(bytes(flipped))
    _one_line_error(p, "corrupted")


def _rewrite(path, out, tensors=None, meta_update=None, drop=()):
    """Re-save a model file with edited tensors/metadata (a file mole itself would not write)."""
    from safetensors.torch import load as st_load
    blob = path.read_bytes()
    (n,) = struct.unpack("<Q", blob[:8])
    meta = json.loads(blob[8:8 + n])["__metadata__"]
    meta.update(meta_update or {})
    for k in drop:
        meta.pop(k)
    t = tensors if tensors is not None else st_load(blob)
    out.write_bytes(st_save(t, metadata=meta))
    return out


def test_files_that_are_not_mole_models_or_disagree_with_their_architecture(saved, tmp_path):
    path, params, _, _ = saved
    foreign = tmp_path / "foreign.safetensors"
    foreign.write_bytes(st_save({"w": torch.zeros(2)}, metadata={"format": "pt"}))
    _one_line_error(foreign, "not a mole model")
    _one_line_error(_rewrite(path, tmp_path / "noenv.safetensors", drop=("env",)), "env")
    _one_line_error(_rewrite(path, tmp_path / "v9.safetensors", meta_update={"schema_version": "9"}), "schema")
    _one_line_error(_rewrite(path, tmp_path / "arch.safetensors", meta_update={"architecture": "[1"}),
                    "architecture")
    # tensors of the wrong shape, with a digest that matches them (so only the shape check is left)
    from safetensors.torch import load as st_load

    from mole_cli.io.checkpoint import _tensors_digest
    tensors = st_load(path.read_bytes())
    tensors["l1.weight"] = torch.zeros(8, 15)
    bad = _rewrite(path, tmp_path / "shape.safetensors", tensors=tensors,
                   meta_update={"tensors_sha256": _tensors_digest(tensors)})
    _one_line_error(bad, "l1.weight")
    tensors = st_load(path.read_bytes())
    tensors["l0.bias"] = tensors["l0.bias"].to(torch.bfloat16)
    bad = _rewrite(path, tmp_path / "dtype.safetensors", tensors=tensors,
                   meta_update={"tensors_sha256": _tensors_digest(tensors)})
    _one_line_error(bad, "float32")


def test_load_to_device_argument(saved):
    path = saved[0]
    params, model, _ = load_model(path, device="cpu")
    assert model.device == torch.device("cpu") and params["l0.weight"].device == torch.device("cpu")
