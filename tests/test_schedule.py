"""Schedule parsing: presets, the string form, and clean errors for anything malformed."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tasks
from mole_cli.errors import MoleError
from tasks.schedule import parse_schedule

POINT = tasks.ENVS["point"]
FAMILY = POINT.family("switch")


def test_string_form_segments_and_steps():
    s = parse_schedule("normal:500,reversed:300,normal:200", FAMILY)
    assert s.task_names == ["normal", "reversed", "normal"]
    assert s.steps == 1000
    assert s.boundaries() == [0.0, 500.0, 800.0]


def test_segment_switches_at_the_step_it_says():
    s = parse_schedule("normal:500,reversed:500", FAMILY)
    assert s.segment_at(499, 0.0) == 0
    assert s.segment_at(500, 0.0) == 1
    assert s.segment_at(10_000, 0.0) == 1  # past the end the last segment holds


def test_group_repeat_expands():
    s = parse_schedule("(normal:100,reversed:100)*3", FAMILY)
    assert s.task_names == ["normal", "reversed"] * 3
    assert s.steps == 600


def test_nested_groups():
    s = parse_schedule("((normal:1,reversed:2)*2,weak:3)*2", FAMILY)
    assert s.task_names == ["normal", "reversed", "normal", "reversed", "weak"] * 2


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "empty"),
        ("normal", "expected name:length"),
        ("normal:0", "positive length"),
        ("normal:-5", "expected name:length"),
        ("nosuch:10", "valid tasks"),
        ("normal:10,,reversed:10", "expected name:length"),
        ("(normal:10", "unbalanced"),
        ("normal:10)*2", "unbalanced"),
        ("normal:1.5", "whole steps"),
        ("()*3", "empty group"),
    ],
)
def test_malformed_strings_are_one_line_errors(text, fragment):
    with pytest.raises(MoleError) as info:
        parse_schedule(text, FAMILY)
    msg = str(info.value)
    assert fragment in msg
    assert "\n" not in msg


def test_every_preset_parses_for_every_env():
    for env_name, spec in tasks.ENVS.items():
        for name in spec.schedules:
            sched = spec.schedule(name)
            assert sched.steps > 0, (env_name, name)
            assert len(sched.segments) >= 1


def test_custom_string_finds_its_family():
    assert POINT.schedule_family("normal:5,reversed:5") == "switch"
    cheetah = tasks.ENVS["cheetah"]
    assert cheetah.schedule_family("normal:5,sign-negative:5") == "malfunction"
    assert cheetah.schedule_family("flat:5,basin:6") == "slopes"
    with pytest.raises(MoleError, match="no family"):
        cheetah.schedule_family("normal:5,basin:5")


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="normalreversedwk:,()*0123456789.- x", max_size=40))
def test_fuzz_parser_parses_or_raises_the_clean_error(text):
    try:
        s = parse_schedule(text, FAMILY)
    except MoleError as err:
        assert "\n" not in str(err)
        return
    assert all(seg.length > 0 and math.isfinite(seg.length) for seg in s.segments)
    assert all(seg.task.name in FAMILY.tasks for seg in s.segments)
