"""mole bench --breakdown: a MOLe step split into plan, E+M and simulation, and into operators."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from mole_cli.cli import app
from mole_cli.stages.bench_breakdown import SMALL_SIDE, _category


def test_matmuls_are_told_apart_by_shape_and_section():
    hidden = [[200, 500], [500, 500], [500]]
    first = [[200, 27], [27, 500], [500]]
    assert _category("aten::addmm", hidden, "plan") == "hidden-layer GEMMs"
    assert _category("aten::addmm", first, "plan") == "small first/last-layer matmuls"
    assert _category("aten::mm", [[64, 500], [500, 500]], "E+M update").startswith("matmuls, forward and backward")
    assert _category("AddmmBackward0", hidden, "E+M update") == "autograd nodes"
    assert _category("aten::topk", [[200]], "plan").startswith("sampling")
    assert _category("aten::relu", [[200, 500]], "plan").startswith("other operators")
    assert SMALL_SIDE < 500


def test_breakdown_cli_prints_and_keeps_the_parts(tmp_path):
    out = tmp_path / "b.json"
    result = CliRunner().invoke(app, ["bench", "--breakdown", "--preset", "full", "--repeats", "3", "--threads", "1",
                                      "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert "| plan (wall) |" in result.output and "| E+M update (wall) |" in result.output
    parts = {p["name"]: p["ms"] for p in json.loads(out.read_text())["parts"]}
    total = parts["whole step (median)"]
    walls = [parts[k] for k in ("plan (wall)", "E+M update (wall)", "simulate (wall)")]
    assert total > 0 and min(walls) > 0 and sum(walls) == pytest.approx(total, rel=1e-9)
    assert walls[0] == max(walls)  # at paper scale the plan is most of a step


def test_step_parts_split_the_median_step_by_the_middle_steps_shares():
    from mole_cli.stages.bench_breakdown import step_parts

    # Nine steps, each planned in 3/4 of it; one load spike that is all planning.
    plan = [7.5, 7.5, 7.5, 7.5, 7.5, 7.5, 7.5, 7.5, 99.0]
    sim = [2.5] * 8 + [1.0]
    total = np.array(plan) + np.array(sim)
    got = step_parts(total, {"plan": plan, "simulate": sim})
    assert got == pytest.approx({"total": 10.0, "plan": 7.5, "simulate": 2.5})
