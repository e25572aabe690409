"""Settings of MOLe's online mixture (``MixtureConfig``) and their CLI form (``key=value,...``)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from mole_cli.errors import MoleError
from mole_cli.learning.functional import (
    INNER_LR,
    MAX_GRAD_NORM,
    StepSize,
    check_max_norm,
)
from mole_cli.learning.online_optimizer import (
    PAPER_ANCHOR,
    PAPER_OPTIMIZER,
    check_anchor,
    parse_optimizer,
)
from mole_cli.online.change import DETECTORS
from mole_cli.online.change import check_settings as check_cusum_settings
from mole_cli.online.crp import check_forget

LIKELIHOODS = ("gaussian", "temperature")
ACTIVE_RULES = ("loss", "posterior")


@dataclass(frozen=True)
class MixtureConfig:
    """Settings of the online mixture; the defaults follow the paper."""

    alpha: float = 1.0  # CRP concentration α (paper Table "run-time": 1; original code: 1)
    lr: StepSize = INNER_LR  # M-step step size β (one, or one per parameter tensor), scaled by each component's posterior (paper: 0.01; code: 0.01)
    likelihood: str = "gaussian"  # "gaussian": log p = -0.5·n_values·mse/σ² (paper); "temperature": -mse/temperature (code)
    temperature: float = 0.02  # temperature on the mean normalised MSE (original code: 0.02)
    sigma2: float = 1.0  # constant variance σ² of the Gaussian, in normalised units (paper: unstated)
    crp_window: int | None = None  # the CRP counts cover this many recent steps (paper: None, cumulative; code: 20)
    crp_forget: str = "clear"  # windowed counts: "clear" them every crp_window steps (code), or "slide" over the last crp_window
    max_components: int | None = None  # no new task is proposed once this many exist (paper: None; code: 5)
    em_iters: int = 1  # E+M rounds per time step, rolling back the M step in between (paper: 1)
    proposal_lr: StepSize = INNER_LR  # step size η adapting θ* into a new-task proposal (paper: inner lr 0.01)
    vectorize: bool = False  # E step: all components' losses in one torch.func.vmap call (stacks them)
    min_update_prob: float = 1e-6  # skip the M step of components with P below this (0: update every one)
    score_window: int | None = None  # E step on the newest this many transitions (paper and code: None, the whole newest K)
    proposal_window: int | None = None  # transitions the proposal adapts on, just before the E step's (paper: None, K)
    proposal_steps: int = 1  # SGD steps from θ* that make the proposal (paper: 1)
    active_rule: str = "loss"  # plan with: "loss", the lowest loss on the newest K after the update (code); "posterior", the MAP task (paper)
    holdout: bool = False  # M step on the newest K minus the E step's window, which then no component has learned from (paper: False)
    max_grad_norm: float | None = MAX_GRAD_NORM  # clip the M step's and the proposal's gradient norm (paper: None); a trial sets the methods' one
    m_steps: int = 1  # SGD steps of each component's M step per time step, each from the last (paper: 1)
    optimizer: str = PAPER_OPTIMIZER  # the M step's: sgd at lr (paper) or adam[:LR], Adam scaled by the posterior; a trial sets the methods' one
    anchor: float = PAPER_ANCHOR  # each M step starts a fraction anchor·P_i of the way back to the component's opening parameters (θ* for the first; paper: 0); a trial sets the methods' one
    detector: str = "none"  # "cusum": roll the planning component back and hold it when its own error jumps (change.py; paper: none)
    cusum_threshold: float = 20.0  # CUSUM alarm threshold h in nats (chosen on ten validation streams: 15-30 alike)
    cusum_ratio: float = 5.0  # error inflation c the CUSUM tests for (> 1; validation: 5 over 2, 3, 8)
    cusum_rate: float = 0.05  # EMA rate of the planning component's in-control error level
    cusum_relative: bool = False  # detect on the error divided by θ*'s on the same transition (what the state, not the task, does to it)
    adapt_from_change: bool = False  # a component opened after an alarm learns only from transitions since the change point (paper: no detector)

    def __post_init__(self) -> None:
        if self.likelihood not in LIKELIHOODS:
            raise MoleError(f"unknown likelihood {self.likelihood!r}; valid choices: {', '.join(LIKELIHOODS)}")
        for name in ("alpha", "temperature", "sigma2"):  # `not v > 0` also refuses NaN
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise MoleError(f"mixture {name} must be a finite number > 0, got {value}")
        for name in ("lr", "proposal_lr"):
            value = getattr(self, name)
            sizes = value.values() if isinstance(value, dict) else [value]
            if not all(math.isfinite(float(v)) and float(v) >= 0 for v in sizes):
                raise MoleError(f"mixture {name} must be a finite number >= 0, got {value}")
        if self.crp_window is not None and self.crp_window < 1:
            raise MoleError(f"mixture crp_window must be >= 1 or None, got {self.crp_window}")
        if self.em_iters < 1:
            raise MoleError(f"mixture em_iters must be >= 1, got {self.em_iters}")
        if not 0.0 <= self.min_update_prob < 1.0:
            raise MoleError(f"mixture min_update_prob must be in [0, 1), got {self.min_update_prob}")
        check_forget(self.crp_forget)
        if self.active_rule not in ACTIVE_RULES:
            raise MoleError(f"unknown active_rule {self.active_rule!r}; valid choices: {', '.join(ACTIVE_RULES)}")
        for name in ("score_window", "proposal_window"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise MoleError(f"mixture {name} must be >= 1 or None, got {value}")
        if self.proposal_steps < 1:
            raise MoleError(f"mixture proposal_steps must be >= 1, got {self.proposal_steps}")
        check_max_norm(self.max_grad_norm, "mixture max_grad_norm")
        if self.m_steps < 1:
            raise MoleError(f"mixture m_steps must be >= 1, got {self.m_steps}")
        parse_optimizer(self.optimizer)
        check_anchor(self.anchor, "mixture anchor")
        if self.max_components is not None and self.max_components < 1:
            raise MoleError(f"mixture max_components must be >= 1 or None, got {self.max_components}")
        if self.detector not in DETECTORS:
            raise MoleError(f"unknown detector {self.detector!r}; valid choices: {', '.join(DETECTORS)}")
        check_cusum_settings(self.cusum_threshold, self.cusum_ratio, self.cusum_rate)
        if self.holdout and self.score_window is None:
            raise MoleError("mixture holdout needs a score_window (the transitions it holds out of the M step)")
        if self.adapt_from_change and self.detector == "none":
            raise MoleError("mixture adapt_from_change needs a detector (it learns from the detected change point); "
                            f"valid choices: {', '.join(d for d in DETECTORS if d != 'none')}")


#: Named sets of mixture settings, usable as a word in ``--mixture`` (later key=value pairs override
#: them). ``detecting``: the change-detecting mixture that keeps one component per task on the
#: motor-malfunction cheetah's alternating schedules with ``--adapt gains`` (docs/results/gains.md).
NAMED_MIXTURES: dict[str, str] = {
    "detecting": "detector=cusum,sigma2=1,proposal_steps=10,crp_window=none,alpha=0.01,adapt_from_change=1",
}


def parse_mixture_settings(text: str, overrides: str = "") -> dict:
    """``"key=value,key=value"`` -> validated MixtureConfig overrides (CLI form); "" -> {}. A word
    from ``NAMED_MIXTURES`` stands for its settings. A key may be given once in ``text`` and once
    more in ``overrides`` (which wins); the two are validated together."""
    out: dict = {}
    for part in (text, overrides):
        _parse_items(part, out)
    MixtureConfig(**out)  # validates ranges and choices
    return out


def _parse_items(text: str, out: dict) -> None:
    """Add the settings of ``text`` to ``out``; a key set twice in ``text`` is an error (one set by
    a named mixture may be overridden)."""
    fields = {f.name: f for f in dataclasses.fields(MixtureConfig) if f.name != "vectorize"}
    given: set[str] = set()
    for item in filter(None, (x.strip() for x in text.split(","))):
        if item in NAMED_MIXTURES:
            out.update(parse_mixture_settings(NAMED_MIXTURES[item]))
            continue
        key, sep, raw = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in fields:
            raise MoleError(f"bad mixture setting {item!r}; form key=value with key one of {', '.join(fields)}, "
                            f"or a named mixture: {', '.join(NAMED_MIXTURES)}")
        if key in given:
            raise MoleError(f"mixture setting {key} is given more than once in {text!r}")
        given.add(key)
        raw = raw.strip()
        default = getattr(MixtureConfig(), key)
        try:
            if raw.lower() == "none" and key in ("crp_window", "max_components", "score_window", "proposal_window",
                                                 "max_grad_norm"):
                value = None
            elif key in ("likelihood", "active_rule", "detector", "crp_forget", "optimizer"):
                value = raw
            elif key in ("holdout", "cusum_relative", "adapt_from_change"):
                value = {"1": True, "true": True, "0": False, "false": False}[raw.lower()]
            elif key in ("crp_window", "max_components", "em_iters", "score_window", "proposal_window",
                         "proposal_steps", "m_steps"):
                value = int(raw)
            else:
                value = float(raw)
        except KeyError:
            raise MoleError(f"mixture setting {key} needs true or false (1 or 0), got {raw!r}") from None
        except ValueError:
            raise MoleError(f"mixture setting {key} needs a {'whole number' if isinstance(default, int) else 'number'}, "
                            f"got {raw!r}") from None
        out[key] = value
