from mole_cli.report.analysis import segment_components, task_matching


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
