"""Run configurations: one frozen dataclass per stage, resolved from a preset plus CLI overrides.

Presets (paper appendix, "Hyperparameters"):
- ``paper``: the paper's numbers (3x500 model, 12 iterations x 50 epochs, 16 tasks and ~2400
  steps per iteration, K = 16, outer lr 0.001, inner lr 0.01, 1000 candidates x horizon 10).
- ``full``: the paper's sizes with the settings that work here, what the shipped priors use:
  inner step η = 0.1 instead of 0.01 (at 0.01 one step from the prior changed the held-out query
  loss by ~1%: MAML learned to predict without using the step; at 0.1 the adapted/unadapted
  ratio was 0.80-0.84), the ``shaped`` planner score instead of the bare reward (the cheetah
  flipped even under the true simulator), CEM with time-correlated noise instead of random
  shooting at the same budget (with the true simulator as its model the crawler walks at 0.75
  m/s instead of 0.13: white noise at 100 Hz explores no gait), K = 64 instead of 16 (see the
  preset), bf16 planning during on-policy collection (picks the fp32 action at about half the
  cost; ``docs/results/speed.md``), 86,400 random-action transitions at iteration 0 and 10 epochs
  per iteration instead of 2,400 and 50 (the plain model memorised its 28,800 on-policy
  transitions; with the random data added it runs the cheetah about twice as fast:
  ``docs/results/locomotion.md``, fifth round). The plain model keeps its last epoch in every preset:
  ``plain_epochs="best-val"`` cuts its held-out loss (cheetah-malfunction 0.264 -> 0.212,
  crawler 0.548 -> 0.337) but planned worse in closed loop (``docs/results/locomotion.md``).
  Trials under ``full``, ``default`` and ``test`` run MOLe with ``WORKING_MIXTURE`` (see there).
- ``default``: a smaller model and loop that a 2-core laptop finishes in minutes, with ``full``'s
  settings but its random-data budget and epochs (iteration 0 collects one iteration's worth).
- ``test``: tiny, for the test suite (seconds).

The paper's values are the dataclass defaults, so ``paper`` is the paper's table literally; the
one setting it adds, the planner precision of on-policy collection (``COLLECT_PRECISION``), is
not in the paper's table and picks the same actions.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from mole_cli.errors import unknown_choice
from mole_cli.learning.action_gain import GAIN_LR, PAPER_ADAPT, check_adapt
from mole_cli.learning.fit import SELECTIONS
from mole_cli.learning.functional import INNER_LR, MAX_GRAD_NORM
from mole_cli.learning.online_optimizer import PAPER_ANCHOR, PAPER_OPTIMIZER
from mole_cli.planning.planner import PlannerConfig, planner_config
from tasks.base import PAPER_HEIGHTS
from tasks.schedule import PAPER_TRAIN_SET


@dataclass(frozen=True, kw_only=True)
class PlanningFields:
    """The planner settings every stage that plans records (``planner.PlannerConfig`` is built
    from them; paper: random shooting, 1000 candidates x horizon 10)."""

    planner: str = "rs"  # planner.PLANNERS (paper: random shooting)
    n_candidates: int | None = None  # per planner iteration; None: the planner's default (rs: 1000)
    horizon: int = PlannerConfig.horizon
    precision: str = "fp32"  # planner precision (fp32 or bf16)

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    def records(self, recorded_json: str) -> bool:
        """True when a run's recorded config is this one. A setting the record lacks (it was added
        to mole after the run) counts at its default, which is what that run did."""
        return not self.differences(recorded_json)

    def differences(self, recorded_json: str) -> dict[str, tuple[Any, Any]]:
        """Each setting whose recorded value (a missing one at its default) is not this config's:
        name -> (recorded, this config's)."""
        defaults = {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()
                    for f in dataclasses.fields(self)
                    if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING}
        recorded = {**json.loads(json.dumps(defaults)), **json.loads(recorded_json)}
        now = json.loads(self.to_json())
        return {k: (recorded.get(k), now.get(k)) for k in sorted(set(recorded) | set(now)) if recorded.get(k) != now.get(k)}

    def planner_settings(self) -> PlannerConfig:
        return planner_config(self.planner, n_candidates=self.n_candidates, horizon=self.horizon,
                              precision=self.precision)


@dataclass(frozen=True)
class MetaTrainConfig(PlanningFields):
    """The MBRL loop with a MAML prior and a plain model trained on the same data (paper Sec. 6)."""

    env: str
    family: str
    preset: str
    seed: int = 0
    iterations: int = 12  # MBRL iterations; iteration 0 collects with random actions (paper: 12)
    epochs: int = 50  # passes over the aggregated data per iteration (paper: 50)
    prior_epochs: int | None = None  # the MAML prior's passes per iteration; None: ``epochs`` (paper: the same 50)
    prior_init: str = "random"  # the prior's weights at iteration 0: "random" (paper) or "plain" (the plain model's, trained first)
    tasks_per_iteration: int = 16  # rollouts, one freshly sampled training task each (paper: 16)
    steps_per_iteration: int = 2400  # transitions per iteration over all rollouts (paper: 2000-3000)
    random_steps: int | None = None  # random-action transitions of iteration 0; None: steps_per_iteration (paper)
    k: int = 16  # inner (support) window, transitions (paper: 16)
    m: int = 16  # outer (query) window, transitions (paper: K = M = 16; may differ here)
    meta_batch: int = 16  # tasks (windows) per meta-step
    inner_lr: float = INNER_LR  # η, MAML inner SGD step (paper: 0.01); recorded in the prior, used online
    inner_step: str = "fixed"  # "fixed" η, or "learned": one step size per parameter tensor, from η (per-layer Meta-SGD)
    inner_max_grad_norm: float | None = None  # clip each window's inner gradient to this norm, as the online steps clip (paper: None)
    outer_lr: float = 0.001  # Adam, outer loop (paper: 0.001)
    first_order: bool = False  # first-order MAML instead of second order
    batch_size: int = 512  # plain-model supervised minibatch
    plain_epochs: str = "last"  # plain model after each iteration: "last" epoch (paper) or "best-val" (lowest held-out loss)
    hidden: tuple[int, ...] = (500, 500, 500)
    train_set: str = PAPER_TRAIN_SET  # the family's training distribution ("paper": its own; slopes also "steep")
    heights: str = PAPER_HEIGHTS  # observed heights measured from the "world" (paper) or the "ground" under the torso
    score: str = "paper"  # planner score during on-policy collection (tasks.base.SCORES)
    control_dt: float | None = None  # seconds per control step; None: the task's (resolved and recorded)
    val_fraction: float = 0.1  # share of rollouts held out for validation losses
    device: str = "cpu"


@dataclass(frozen=True)
class TrialConfig(PlanningFields):
    """One online-adaptation trial (paper Sec. 7; Algorithm 1 inside MPC)."""

    env: str
    family: str
    schedule: str
    method: str
    seed: int
    preset: str
    steps: int  # control steps after the warm-up
    k: int | None = None  # window of recent transitions per online update; None: the model's K (paper: 16)
    lr: float | dict[str, float] | None = None  # online step of every adapting method; None: the model's η (paper: 0.01)
    online_steps: int = 1  # SGD steps per time step of k-shot / continued / mbrl-online (paper: 1)
    online_optimizer: str = PAPER_OPTIMIZER  # of continued, mbrl-online and MOLe's M step: sgd (paper) or adam[:LR]
    online_anchor: float = PAPER_ANCHOR  # those steps start this fraction of the way back to their first parameters (paper: 0)
    max_grad_norm: float | None = MAX_GRAD_NORM  # clip every online step's gradient norm to this (paper: None)
    adapt: str = PAPER_ADAPT  # what online steps adapt: network (paper), gains (per-actuator gains) or both
    gain_lr: float = GAIN_LR  # step size of the actuator gains' online step (adapt gains / both)
    score: str = "shaped"  # what the planner maximises (tasks.base.SCORES); the reward reported is the paper's
    mixture: dict[str, Any] = field(default_factory=dict)  # MixtureConfig overrides
    prior: str = ""  # path of the MAML prior used
    plain: str = ""  # path of the plain MBRL model used
    control_dt: float | None = None  # the task's control step (recorded; a model trained at another rate is refused)
    heights: str | None = None  # observed heights' reference (tasks.base.HEIGHT_REFERENCES); None: the model's
    settings_from_model: tuple[str, ...] = ()  # which of k, lr, heights came from the model file (the rest were given)
    device: str = "cpu"


#: The planner of every preset but ``paper`` (see the module docstring).
DEFAULT_PLANNER = "cem"
#: Robots whose working planner is another: the crawler plans over its tripod gait's parameters.
#: With CEM over raw actions its learned models walked at 0.06-0.16 m/s against the true
#: simulator's 0.64; over the gait, a plain model on 86,400 random transitions walked at 1.12 m/s
#: against the true simulator's 1.26 (``docs/results/locomotion.md``).
ROBOT_PLANNERS = {"crawler": "gait"}

#: The settings that work here, on top of the paper's sizes (see the module docstring). Training
#: keeps the paper's world heights: a terrain pair trained on heights above the ground planned worse
#: on ``basin`` than the shipped world-height pair (one training each), and the shipped pair given
#: heights above the ground in a trial ranks better on a ramp but climbs no more often
#: (docs/results/locomotion.md, eighteenth round).
_WORKING = dict(inner_lr=0.1, score="shaped", planner=DEFAULT_PLANNER)

#: Planner precision of on-policy collection in the presets that do not fix one: bf16 where the
#: CPU multiplies bf16 natively, fp32 elsewhere (``runtime.resolve_precision``). The paper's
#: random shooting in bf16, with its fp32 re-scoring of the finalists, picked the fp32 action on
#: 150 of 150 steps with each family's shipped prior, at 14 ms a plan against 44 ms in fp32
#: (``docs/results/speed.md``); collection was two thirds of a paper-preset training's wall time.
#: ``full`` and ``default`` plan with CEM, whose bf16 plans are not bound to fp32's; they use it
#: for its speed (the shipped priors collected in bf16). Where bf16 is emulated (an AVX2 CPU) it is
#: about 30x slower than fp32, so no preset fixes bf16.
COLLECT_PRECISION = "auto"

_META_PRESETS: dict[str, dict[str, Any]] = {
    "paper": dict(precision=COLLECT_PRECISION),
    # 8 rollouts of 300 steps instead of 16 of 150: at 100 Hz 150 steps are 1.5 s, too short for
    # on-policy data to reach the speeds a 2000-step trial runs at. Same transitions per iteration.
    # K = 64: at 100 Hz, 16 transitions are 0.16 s, too little of a task for one step to learn
    # from; 64 (0.64 s) is close to the 0.8 s that the paper's K = 16 covered at 20 Hz.
    # 86,400 random transitions at iteration 0 (random data costs only simulation): with the
    # on-policy 28,800 that is 19 min of robot time at 100 Hz, near the paper's 24 min (its 28,800 at
    # 20 Hz); without them the plain model memorises its rollouts. 10 epochs instead of 50 keep the
    # gradient steps near the paper preset's on 4x the data.
    "full": dict(**_WORKING, precision=COLLECT_PRECISION, tasks_per_iteration=8, k=64, m=16, random_steps=86_400, epochs=10),
    # MAML needs thousands of meta-steps before one lr-0.01 step adapts well; with little data
    # an epoch is only a few meta-steps, hence more epochs than the paper's 50.
    "default": dict(
        **_WORKING, precision=COLLECT_PRECISION, iterations=5, epochs=100, tasks_per_iteration=16, steps_per_iteration=1600,
        hidden=(256, 256, 256),
    ),
    "test": dict(
        **_WORKING, iterations=2, epochs=5, tasks_per_iteration=4, steps_per_iteration=200, k=8, m=8,
        meta_batch=8, hidden=(32, 32), n_candidates=32, horizon=5, batch_size=64,
    ),
}

#: MOLe's component cap in every trial preset but ``paper`` (the paper's mixture is unbounded; the
#: original code's cap is 5). Uncapped, a transient the current components explain badly opens a
#: new one almost every step (a fresh one-step proposal wins by a hair under the sharp Gaussian
#: likelihood): 26 components in 2 of 10 alternating-malfunction trials, 17 on one hill trial, and
#: an early-iteration prior's step time grew 5x over 1,300 steps (``docs/results/adaptation.md``).
MAX_COMPONENTS = 5

#: MOLe's mixture in every trial preset but ``paper``: the cap, and an E step that the components
#: cannot have fit already. The paper's E step scores the whole newest K, on which every component
#: took its M steps the K-1 steps before, so a fresh proposal never wins and MOLe runs as
#: ``continued`` (one component on 3 of 5 alternating-malfunction seeds). Scored on the newest 4
#: transitions (``score_window``) with σ² = 4 (a likelihood over 4 x 18 values, not 64 x 18), the
#: MAP component planning (``active_rule``) and the CRP counts cleared every 100 steps (the
#: original code clears them every 20): chosen on replays of a pilot stream, then measured in
#: closed loop on 5 seeds of ``alternate500``: 703 ± 392 against 473 for the paper's mixture
#: (+230 [88, 360]) and 547 for ``continued`` (``docs/results/detection.md``).
WORKING_MIXTURE: dict[str, Any] = dict(max_components=MAX_COMPONENTS, score_window=4, sigma2=4.0,
                                       crp_window=100, active_rule="posterior")

#: A robot's own settings in every trial preset but ``paper``, on top of the preset's. The crawler's
#: online steps clip their gradient at norm 3 (``max_grad_norm``): where a contact changes, a window's
#: gradient is 10-80x the median one (prior: median 2.3, max 22), and one step of η along it
#: undoes the step's average gain (one step / no step on 12 held-out tasks: 2.96 unclipped, 0.83
#: clipped at 3). On ``alternate500`` (3 seeds, paired) it kept MOLe and continued from collapsing
#: on seed 0 (689 -> 1379, 1147 -> 1449): MOLe +301 [78, 690], continued +84, k-shot -24,
#: mbrl-online -19 (``docs/results/adaptation.md``, "a clipped online step"). The cheetah's steps
#: have not been measured with it.
#:
#: The cheetah plans over 5 control steps (0.05 s) instead of the paper's 10: under CEM its shipped
#: plain models run faster at H = 5 (motor malfunctions 1.19 m/s against 1.02, return 2132 against
#: 1698; terrain 1.32 against 1.29, 3 seeds x 2000 steps) at half the plan's cost, though the true
#: simulator, which can use the longer lookahead, runs slower at 5 (1.61 m/s against 2.65). On
#: ``alternate500`` MOLe returned 600 against 285 at H = 10, ahead on each of 3 seeds, and stayed
#: upright on 97-100% of steps instead of 27-41%. Where the motors are reversed for a whole trial,
#: though, Adam's online steps find a gait forward at H = 10 and not at 5 (``--horizon 10``):
#: ``docs/results/locomotion.md``, thirteenth round. CEM keeps its 200 candidates x 5 iterations;
#: 400 candidates at H = 5 planned worse, with the model and with the true simulator (one seed).
ROBOT_TRIAL_SETTINGS: dict[str, dict[str, Any]] = {"crawler": dict(max_grad_norm=3.0), "cheetah": dict(horizon=5)}

#: A task family's own settings in every trial preset but ``paper``, on top of its robot's. On
#: terrain the observed heights are measured from the ground under the torso (``--heights world``
#: is the paper's): a model sees no terrain, and on a ramp the world's z puts the robot where its
#: flat-ground training data never stood. Given heights above the ground, with no retraining, the
#: shipped world-trained plain model ranks action sequences on a ramp at Spearman 0.56 / 0.44
#: instead of 0.06 / 0.19, and in closed loop climbs ``landscape``'s 3.2° ramp on every seed
#: (return +827 [758, 901], final x 21.8 m against 13.1; ``steep`` +142; ``hill``, ``basin`` and
#: the prior's methods within noise; 60 trials, docs/results/locomotion.md, eighteenth round). On
#: flat ground the two are the same. A model trained with ground heights is observed so under every preset.
FAMILY_TRIAL_SETTINGS: dict[tuple[str, str], dict[str, Any]] = {("cheetah", "slopes"): dict(heights="ground")}

_TRIAL_PRESETS: dict[str, dict[str, Any]] = {
    # The paper plans on the bare reward; k and lr still default to the model's own K and η
    # (a paper-preset prior records the paper's 16 and 0.01).
    "paper": dict(planner="rs", score="paper"),
    "full": dict(score="shaped", planner=DEFAULT_PLANNER, mixture=WORKING_MIXTURE),
    "default": dict(score="shaped", planner=DEFAULT_PLANNER, mixture=WORKING_MIXTURE),
    "test": dict(n_candidates=64, horizon=5, score="shaped", planner=DEFAULT_PLANNER, mixture=WORKING_MIXTURE),
}

PRESETS = tuple(_META_PRESETS)
INNER_STEPS = ("fixed", "learned")
PRIOR_INITS = ("random", "plain")


def _resolve(preset_values: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Preset values with the given (non-None) overrides on top. A preset's candidate count is
    its planner's: another planner requested without a count gets that planner's own default."""
    given = {k: v for k, v in overrides.items() if v is not None}
    # Settings that are dicts (the trial's mixture) merge key by key: --mixture alpha=2 keeps the
    # preset's component cap.
    values = {k: dict(v) if isinstance(v, dict) else v for k, v in preset_values.items()}  # never the preset's own dict
    values |= {k: {**preset_values[k], **v} if isinstance(preset_values.get(k), dict) else v for k, v in given.items()}
    if "planner" in given and given["planner"] != preset_values.get("planner", "rs") and "n_candidates" not in given:
        values.pop("n_candidates", None)
    return values


def working_planner(env: str) -> str:
    """The planner the working presets use for robot ``env``."""
    return ROBOT_PLANNERS.get(env, DEFAULT_PLANNER)


def _for_robot(preset_values: dict[str, Any], env: str) -> dict[str, Any]:
    """A preset's values for robot ``env``: a working preset plans with the robot's own planner."""
    if preset_values.get("planner") == DEFAULT_PLANNER:
        return {**preset_values, "planner": working_planner(env)}
    return preset_values


def meta_train_config(env: str, family: str, preset: str, **overrides: Any) -> MetaTrainConfig:
    if preset not in _META_PRESETS:
        raise unknown_choice("preset", preset, list(_META_PRESETS))
    values = _resolve(_for_robot(_META_PRESETS[preset], env), overrides)
    if values.get("inner_step", "fixed") not in INNER_STEPS:
        raise unknown_choice("inner step", values["inner_step"], list(INNER_STEPS))
    if values.get("prior_init", "random") not in PRIOR_INITS:
        raise unknown_choice("prior-init", values["prior_init"], list(PRIOR_INITS))
    if values.get("plain_epochs", "last") not in SELECTIONS:
        raise unknown_choice("plain-epochs", values["plain_epochs"], list(SELECTIONS))
    if values.get("precision") == "auto":  # resolved here, so the run records what it used
        from mole_cli.runtime import resolve_precision

        values["precision"] = resolve_precision("auto", values.get("device", "cpu"))
    cfg = MetaTrainConfig(env=env, family=family, preset=preset, **values)
    cfg.planner_settings()  # refuses bad planner settings now, before anything is written
    return cfg


def working_horizon(env: str) -> int:
    """The planning horizon of the working trial presets for robot ``env``."""
    return ROBOT_TRIAL_SETTINGS.get(env, {}).get("horizon", PlannerConfig.horizon)


def trial_config(**fields: Any) -> TrialConfig:
    preset = fields["preset"]
    if preset not in _TRIAL_PRESETS:
        raise unknown_choice("preset", preset, list(_TRIAL_PRESETS))
    env = fields.get("env", "")
    robot = {**ROBOT_TRIAL_SETTINGS.get(env, {}), **FAMILY_TRIAL_SETTINGS.get((env, fields.get("family", "")), {})} \
        if preset != "paper" else {}
    values = _resolve({**_for_robot(_TRIAL_PRESETS[preset], env), **robot}, fields)
    check_adapt(values.get("adapt", PAPER_ADAPT))
    cfg = TrialConfig(**values)
    cfg.planner_settings()  # refuses bad planner settings now, before anything is written
    return cfg
