"""A batch of transitions (s, a, s'), the unit every learning component works on.

Shapes: obs (..., N, S), action (..., N, A), next_obs (..., N, S). Leading batch dims are allowed
(e.g. a stack of tasks for MAML). Everything here is plain tensors: no MuJoCo, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class Transitions:
    obs: Tensor
    action: Tensor
    next_obs: Tensor

    def __len__(self) -> int:
        return int(self.obs.shape[-2])

    def __getitem__(self, idx: slice | Tensor) -> "Transitions":
        """Slice along the transition axis (the second-to-last dim)."""
        return Transitions(self.obs[..., idx, :], self.action[..., idx, :], self.next_obs[..., idx, :])

    def to(self, device: torch.device | str, dtype: torch.dtype | None = None) -> "Transitions":
        return Transitions(
            self.obs.to(device=device, dtype=dtype),
            self.action.to(device=device, dtype=dtype),
            self.next_obs.to(device=device, dtype=dtype),
        )

    @staticmethod
    def stack(items: "list[Transitions]") -> "Transitions":
        """Stack equal-length batches along a new leading dim."""
        return Transitions(
            torch.stack([t.obs for t in items]),
            torch.stack([t.action for t in items]),
            torch.stack([t.next_obs for t in items]),
        )

    @staticmethod
    def cat(items: "list[Transitions]") -> "Transitions":
        """Concatenate along the transition axis."""
        return Transitions(
            torch.cat([t.obs for t in items], dim=-2),
            torch.cat([t.action for t in items], dim=-2),
            torch.cat([t.next_obs for t in items], dim=-2),
        )
