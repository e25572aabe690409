"""Choosing actions: model-predictive control on a learned model.

``planner`` (random shooting as in the paper, CEM and MPPI, all on a batched predict callable),
``gait`` (CEM over a task's gait parameters instead of raw actions),
``forward`` (the fast fp32/bf16 forward pass the planner calls), ``agent`` (one online method plus
the planner, stepped once per control step).
"""

from mole_cli.planning import gait  # noqa: F401  registers the gait planner with make_planner
