"""A fresh run.mcap as Foxglove reads it: every JSON Schema within the subset Foxglove's parser
accepts, the protobuf Log channel decodable from the schema the file carries, named state fields."""

from __future__ import annotations

import json

import pytest
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.reader import make_reader

from mole_cli.config import meta_train_config, trial_config
from mole_cli.stages.metatrain import meta_train
from mole_cli.stages.trial import run_trial

FIELD_TYPES = {"boolean", "string", "number", "integer", "object", "array"}
ITEM_TYPES = {"boolean", "string", "number", "integer", "object"}


def foxglove_schema_errors(schema: dict, path: str = "") -> list[str]:
    """What Foxglove's JSON-Schema parser would refuse: the root and every nested object must be
    `"type": "object"`; each property has one `type` string among boolean, string (no content
    encoding but base64), number, integer, object, array; array items the same minus array;
    `oneOf` only as numeric constants (an enum)."""
    errors = []
    if schema.get("type") != "object":
        return [f"{path or 'root'}: type must be \"object\", got {schema.get('type')!r}"]
    for name, field in schema.get("properties", {}).items():
        where = f"{path}.{name}" if path else name
        if "oneOf" in field:
            if not all(isinstance(alt.get("const"), (int, float)) for alt in field["oneOf"]):
                errors.append(f"{where}: oneOf alternatives must be numeric constants")
            continue
        kind = field.get("type")
        if not isinstance(kind, str) or kind not in FIELD_TYPES:
            errors.append(f"{where}: unsupported type {kind!r}")
        elif kind == "string" and field.get("contentEncoding") not in (None, "base64"):
            errors.append(f"{where}: unsupported contentEncoding {field['contentEncoding']!r}")
        elif kind == "object":
            errors += foxglove_schema_errors(field, where)
        elif kind == "array":
            item = field.get("items", {})
            item_kind = item.get("type")
            if not isinstance(item_kind, str) or item_kind not in ITEM_TYPES:
                errors.append(f"{where}[]: unsupported item type {item_kind!r}")
            elif item_kind == "string" and "contentEncoding" in item:
                errors.append(f"{where}[]: array items may not have a contentEncoding")
            elif item_kind == "object":
                errors += foxglove_schema_errors(item, where + "[]")
    return errors


def test_the_rules_refuse_what_foxglove_refuses():
    assert foxglove_schema_errors({"type": "object", "properties": {"x": {"type": ["number", "null"]}}})
    assert foxglove_schema_errors({"type": "object", "properties": {"x": {"type": "null"}}})
    assert foxglove_schema_errors({"type": "object", "properties": {"a": {"type": "array", "items": {"type": "array"}}}})
    assert foxglove_schema_errors({"type": "array"})
    assert not foxglove_schema_errors({"type": "object", "properties": {
        "x": {"type": "number"}, "s": {"type": "string", "contentEncoding": "base64"},
        "o": {"type": "object", "properties": {"b": {"type": "boolean"}}},
        "a": {"type": "array", "items": {"type": "object", "properties": {"i": {"type": "integer"}}}},
        "level": {"oneOf": [{"title": "INFO", "const": 1}, {"title": "WARN", "const": 2}]}}})


@pytest.fixture(scope="module")
def run_mcap(tmp_path_factory):
    root = tmp_path_factory.mktemp("fox")
    meta_train(meta_train_config("point", "switch", "test", iterations=2, epochs=2, steps_per_iteration=96,
                                 tasks_per_iteration=3), root / "models")
    cfg = trial_config(env="point", family="switch", schedule="aba", method="mole", seed=0, preset="test",
                       steps=40, prior=str(root / "models" / "prior.safetensors"))
    run_trial(cfg, root / "run", show_progress=False)
    return root / "run" / "run.mcap"


def test_every_channel_of_a_fresh_run_is_one_foxglove_reads(run_mcap):
    with open(run_mcap, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        channels = {c.topic: (c, summary.schemas[c.schema_id]) for c in summary.channels.values()}
        messages = {}
        for _, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append(message)
    assert {"/mole/step", "/mole/posterior", "/mole/plan", "/mole/event", "/mole/log", "/mole/state"} <= set(channels)
    for topic, (channel, schema) in channels.items():
        if schema.encoding == "jsonschema":
            assert channel.message_encoding == "json", topic
            assert foxglove_schema_errors(json.loads(schema.data)) == [], topic
        else:
            assert (schema.encoding, channel.message_encoding, schema.name) == ("protobuf", "protobuf", "foxglove.Log")
            pool = descriptor_pool.DescriptorPool()
            for file in FileDescriptorSet.FromString(schema.data).file:  # the file alone suffices
                pool.Add(file)
            log_type = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.Log"))
            for message in messages.get(topic, []):
                log = log_type.FromString(message.data)
                assert log.timestamp.ToNanoseconds() == message.log_time and log.message
    obs_names = json.loads(meta["mole.run"]["obs_names"])
    assert obs_names == ["x", "y", "vx", "vy"] and json.loads(meta["mole.run"]["action_names"]) == ["a0", "a1"]
    steps = [json.loads(m.data) for m in messages["/mole/step"]]
    states = [json.loads(m.data) for m in messages["/mole/state"]]
    assert len(states) == len(steps) == 40
    for step, state in zip(steps, states):
        assert [state[n] for n in obs_names] == step["obs"]
        assert [state["act_a0"], state["act_a1"]] == step["action"]
