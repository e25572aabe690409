"""The crawler's gait family: what the ``gait`` planner searches instead of raw 12-D actions.

Parameters (``TripodGait.names``), in the box ``low``..``high``:
  period  gait cycle (s), 0.1-0.6
  swing   hip amplitude, 0-1 of the hip's half-range
  lift    knee command while a leg swings forward (+lift) or pushes back (−lift), 0-1
  turn    left/right hip-amplitude split, −1-1: left hips swing ``swing·(1 + turn)``, right
          hips ``swing·(1 − turn)`` (clipped to the action box), which steers the robot

At phase φ, each leg of tripod k (the crawler's ``TRIPODS``) is at φ + kπ: its hip follows
``swing·sin(·)`` and its knee ``lift·sign(cos(·))``, so ``turn = 0`` is ``crawler.tripod_gait``.
A control step advances the phase by 2π·dt / period. A crippled joint gets its command and
ignores it, as with raw actions; ``turn`` and the amplitudes are what compensate.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

NAMES = ("period", "swing", "lift", "turn")
LOW = (0.1, 0.0, 0.0, -1.0)
HIGH = (0.6, 1.0, 1.0, 1.0)


class TripodGait:
    """Alternating-tripod gaits at control step ``dt`` (an ``ActionFamily``) of a robot whose
    actions are ``joint_names`` ("<leg>_hip" / "<leg>_knee"; left legs start with "L") and whose
    first tripod is ``tripod`` (the other legs form the second)."""

    names = NAMES

    def __init__(self, dt: float, joint_names: tuple[str, ...], tripod: tuple[str, ...]) -> None:
        self.dt = float(dt)
        self.low = torch.tensor(LOW)
        self.high = torch.tensor(HIGH)
        legs = [j.split("_")[0] for j in joint_names]
        self._offset = torch.tensor([0.0 if leg in tripod else math.pi for leg in legs])  # (A,)
        self._hip = torch.tensor([j.endswith("hip") for j in joint_names])
        self._left = torch.tensor([leg.startswith("L") for leg in legs], dtype=torch.float32)

    def sequences(self, params: Tensor, phase: float, horizon: int) -> Tensor:
        """Shapes: params (N, 4) -> (H, N, 12)."""
        p = params.float()
        period, swing, lift, turn = (p[:, i, None, None] for i in range(4))  # (N, 1, 1)
        steps = torch.arange(horizon, dtype=torch.float32)[None, :, None]  # (1, H, 1)
        phi = phase + 2 * math.pi * self.dt * steps / period + self._offset  # (N, H, A)
        side = 1 + turn * (2 * self._left - 1)  # (N, 1, A): 1 + turn on the left, 1 − turn on the right
        actions = torch.where(self._hip, swing * side * torch.sin(phi), lift * torch.sign(torch.cos(phi)))
        return actions.clamp(-1.0, 1.0).transpose(0, 1)

    def phase_step(self, params: Tensor) -> float:
        return 2 * math.pi * self.dt / float(params[0])
