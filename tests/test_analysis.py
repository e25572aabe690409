from mole_cli.report.analysis import (
    detected_switches,
    segment_components,
    task_matching,
    task_switches,
)


def test_task_matching_finds_the_best_one_to_one_map():
    tasks = ["n"] * 4 + ["s"] * 4 + ["n"] * 2
    active = [0, 0, 0, 1, 2, 2, 2, 2, 0, 0]
    acc, mapping = task_matching(tasks, active)
    assert mapping == {"n": 0, "s": 2}
    assert acc == 9 / 10


def test_one_component_explains_at_most_one_task():
    acc, mapping = task_matching(["a", "a", "b", "b"], [0, 0, 0, 0])
    assert acc == 0.5 and len(mapping) == 1


def test_segment_components():
    assert segment_components([0, 0, 1, 1, 1], [3, 3, 1, 2, 2]) == {0: 3, 1: 2}


def test_switches_true_and_detected_with_new_and_recalled_components():
    tasks = ["a"] * 3 + ["b"] * 3 + ["a"] * 2
    active = [0, 0, 0, 0, 1, 1, 0, 2]
    assert task_switches(tasks) == [(3, "b"), (6, "a")]
    assert detected_switches(active) == [(4, 1, True), (6, 0, False), (7, 2, True)]
    assert detected_switches([]) == [] and task_switches(["a"]) == []
