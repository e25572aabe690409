"""Does the robot locomote under the planner? Four measurements, each printed as one table row.

``oracle``   MPC (``--planner``, default the presets' CEM) with the *true simulator* as its model
             (``mujoco.rollout`` of every candidate from the current physics state, scored by the
             env's own planner score on the true next observations): the ceiling any learned
             model can reach.
``model``    the same planner on a trained model file (a plain model, fixed; a prior, unadapted).
``ranking``  model quality where planning needs it: Spearman correlation between the model's
             predicted and the true H-step forward progress of 256 random action sequences,
             averaged over 24 states of held-out random-action rollouts (training tasks);
             ``--adapt`` also after one step on the transitions that led to each state
             (``mole_cli.diagnostics.ranking``).
``rates``    the control-rate study: for each rate, a plain model trained on random-action data
             (equal transitions per rate), its held-out normalised MSE and its ranking correlation.

Per episode: return (the *reported* reward, the paper's), mean forward speed of the centre of
mass along the commanded heading, share of steps upright, and (crawler) share of steps facing
within 45° of the heading. Everything is seeded.

    python -m mole_cli.diagnostics.locomotion oracle  --env cheetah --family malfunction --schedule normal
    python -m mole_cli.diagnostics.locomotion model   --env crawler --family cripple --model mbrl.safetensors
    python -m mole_cli.diagnostics.locomotion ranking --env cheetah --family slopes --model mbrl.safetensors
    python -m mole_cli.diagnostics.locomotion rates   --env cheetah --family malfunction --rates 0.05,0.02,0.01
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import typer

from mole_cli.config import working_horizon, working_planner
from mole_cli.diagnostics import PRECISION_OPT, emit_table, run_cli
from mole_cli.diagnostics.ranking import (  # noqa: F401  (re-exported: result scripts import them from here)
    N_SEQUENCES,
    N_STATES,
    adapted_correlations,
    com_xy,
    held_out_states,
    held_out_states_with_recent,
    ranking_correlation,
    state_correlations,
)
from mole_cli.diagnostics.ranking import spearman as _spearman  # noqa: F401
from mole_cli.errors import MoleError
from mole_cli.planning.gait import check_planner_family
from mole_cli.planning.planner import (
    PlannerConfig,
    parse_planner_settings,
    planner_config,
)
from mole_cli.report.intervals import bootstrap_mean
from mole_cli.runtime import resolve_precision

HEADING_TOLERANCE = math.radians(45.0)


@dataclass(frozen=True)
class EpisodeStats:
    what: str
    env: str
    family: str
    schedule: str
    seed: int
    steps: int
    control_dt: float
    ret: float  # summed reported reward
    speed: float  # m/s of the centre of mass along the heading
    upright: float  # share of steps
    on_heading: float  # share of steps within HEADING_TOLERANCE of the heading (1.0 where no heading)
    wall_s: float
    horizon: int | None = None  # control steps per plan, where a planner chose the actions


def _facing(env, obs: np.ndarray, heading: float) -> bool:
    names = list(env.obs_names)
    if "yaw_sin" not in names:
        return True
    yaw = math.atan2(obs[names.index("yaw_sin")], obs[names.index("yaw_cos")])
    return abs(math.remainder(yaw - heading, 2 * math.pi)) <= HEADING_TOLERANCE


def run_episode(env, act: Callable[[np.ndarray], np.ndarray], steps: int, seed: int, what: str,
                observe: Callable | None = None) -> EpisodeStats:
    """Run ``steps`` control steps from ``env.reset(seed=seed)`` with ``act(obs) -> action``."""
    obs, _ = env.reset(seed=seed)
    total, up, facing, progress, t0 = 0.0, 0, 0, 0.0, time.perf_counter()
    for _ in range(steps):
        heading = float(env.current_command().get("heading", 0.0))
        action = act(obs)
        next_obs, reward, *_ = env.step(action)
        if observe is not None:
            observe(obs, action, next_obs)
        d = com_xy(env, next_obs) - com_xy(env, obs)
        progress += d[0] * math.cos(heading) + d[1] * math.sin(heading)
        total += reward
        up += bool(env.upright(next_obs))
        facing += _facing(env, next_obs, heading)
        obs = next_obs
    return EpisodeStats(what, env.env_name, env.family.name, env.schedule.name, seed, steps, env.control_dt,
                        total, progress / (steps * env.control_dt), up / steps, facing / steps,
                        time.perf_counter() - t0)


class OraclePlanner:
    """A planner whose candidates are scored by the true simulator: ``mujoco.rollout`` of every
    candidate from the current physics state, scored by the env's planner score."""

    def __init__(self, env, config, seed: int, score: str, belief=None) -> None:
        import mujoco
        from mujoco import rollout

        from mole_cli.planning.planner import make_planner

        self.env, self.score = env, score
        #: The env whose physics simulates the candidates: ``env`` itself (None), or another
        #: instance of the same robot under another task (a planner that has not seen a switch).
        self.belief = belief
        self.planner = make_planner(config, env.action_space.low, env.action_space.high, seed=seed,
                                    family=env.action_family())
        self._rollout = rollout.rollout
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._state = np.empty(mujoco.mj_stateSize(env.model, self._spec))
        self._scratch: dict[int, list] = {}  # MjData per simulating model

    def _evaluate(self, obs: np.ndarray, actions_hna: torch.Tensor) -> torch.Tensor:
        import mujoco

        sim = self.belief if self.belief is not None else self.env
        m, fs = sim.model, sim.frame_skip
        actions = actions_hna.permute(1, 0, 2).double().numpy()  # (N, H, A)
        n, h = actions.shape[:2]
        ctrl = np.repeat(sim.ctrl(actions), fs, axis=1)
        # mj_step computes sensors before integrating: the readings after control step h come
        # with physics step (h+1)·fs, so one extra step closes the horizon.
        ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        scratch = self._scratch.setdefault(id(m), [mujoco.MjData(m)])
        states, sensors = self._rollout(m, scratch, self._state[None], ctrl)
        nq, nv = m.nq, m.nv
        qpos = states[:, fs - 1:h * fs:fs, 1:1 + nq]
        qvel = states[:, fs - 1:h * fs:fs, 1 + nq:1 + nq + nv]
        nxt = sim.observe_states(qpos, qvel, sensors[:, fs::fs][:, :h])
        prev = np.concatenate([np.broadcast_to(obs, (n, 1, obs.size)), nxt[:, :-1]], axis=1)
        env = self.env  # the score is the task in force's: its command is known, its dynamics may not be
        score = env.score(torch.from_numpy(prev), torch.from_numpy(actions), torch.from_numpy(nxt),
                          env.current_command(), self.score).sum(-1)
        return score.float()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        import mujoco

        mujoco.mj_getState(self.env.model, self.env.data, self._state, self._spec)
        result = self.planner.plan_with(lambda actions: self._evaluate(obs, actions))
        return result.action.double().numpy()


def oracle_episode(env_name: str, family: str, schedule: str, steps: int, seed: int, n_candidates: int | None = None,
                   horizon: int | None = None, score: str = "shaped", control_dt: float | None = None,
                   planner: str | None = None, planner_settings: dict | None = None) -> EpisodeStats:
    import tasks
    from mole_cli.planning.planner import planner_config

    env = tasks.ENVS[env_name].make(family, schedule, max_steps=steps, control_dt=control_dt)
    planner = planner or working_planner(env_name)
    horizon = working_horizon(env_name) if horizon is None else horizon
    config = planner_config(planner, n_candidates=n_candidates, horizon=horizon, **(planner_settings or {}))
    stats = run_episode(env, OraclePlanner(env, config, seed, score), steps, seed, f"oracle:{planner}")
    return replace(stats, horizon=config.horizon)


def model_episode(env_name: str, family: str, schedule: str, model_path: Path, steps: int, seed: int,
                  n_candidates: int | None = None, horizon: int | None = None, score: str = "shaped",
                  precision: str = "fp32", planner: str | None = None,
                  planner_settings: dict | None = None) -> EpisodeStats:
    """MPC on a trained model, never adapted (method ``mbrl``)."""
    import tasks
    from mole_cli.io.checkpoint import load_model, training_settings
    from mole_cli.planning.agent import make_agent
    from mole_cli.planning.planner import planner_config

    params, model, meta = load_model(model_path, expect_env=env_name, expect_family=family)
    env = tasks.ENVS[env_name].make(family, schedule, max_steps=steps,  # observed as the model was trained
                                    heights=training_settings(meta)["heights"])
    planner = planner or working_planner(env_name)
    horizon = working_horizon(env_name) if horizon is None else horizon
    config = planner_config(planner, n_candidates=n_candidates, horizon=horizon,
                            precision=precision, **(planner_settings or {}))
    agent = make_agent(model, params, "mbrl", env.action_space.low, env.action_space.high, seed=seed,
                       planner=config, family=env.action_family())

    def act(obs: np.ndarray) -> np.ndarray:
        return agent.act(obs, env.score_fn(score)).action

    return replace(run_episode(env, act, steps, seed, f"model:{meta.get('kind', '?')}:{planner}"),
                   horizon=config.horizon)


def rate_study(env_name: str, family: str, rates: list[float], transitions: int, epochs: int,
               hidden: tuple[int, ...], seed: int, horizon: int = PlannerConfig.horizon) -> list[dict]:
    """Per control rate: a plain model trained on ``transitions`` random-action transitions,
    its held-out normalised MSE and ranking correlation (same seed and budget for every rate)."""
    import tasks
    from mole_cli.learning.fit import train_supervised
    from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
    from mole_cli.stages.models import model_config_for
    from mole_cli.stages.rollouts import collect

    rows = []
    for dt in rates:
        env = tasks.ENVS[env_name].make(family, control_dt=dt)
        steps = 150
        train, _ = collect(env, max(1, transitions // steps), steps, seed, stream=0, label=f"{dt} s: collect")
        val, _ = collect(env, max(1, transitions // steps // 8), steps, seed, stream=1, label=f"{dt} s: collect val")
        mcfg = model_config_for(env, hidden)
        data = train.all_transitions()
        model = DynamicsModel(mcfg, Normaliser.fit(data, mcfg))
        gen = torch.Generator().manual_seed(seed)
        params = train_supervised(model, init_params(mcfg, gen), data, epochs, 512, gen,
                                  val=val.all_transitions()).params
        with torch.no_grad():
            val_mse = float(model.loss(params, val.all_transitions()))
            train_mse = float(model.loss(params, data))
        rho = ranking_correlation(env, model, params, horizon=horizon, seed=seed)
        rows.append(dict(control_dt=dt, hz=round(1 / dt), transitions=len(train), train_mse=train_mse,
                         val_mse=val_mse, spearman=rho, lookahead_s=horizon * dt))
    return rows


app = typer.Typer(add_completion=False, help=__doc__.split("\n\n")[0])


HORIZON_OPT = typer.Option(None, "--horizon", help="control steps per plan \\[default: the robot's trial horizon: "
                           + ", ".join(f"{r} {working_horizon(r)}" for r in ("cheetah", "crawler")) + "]")
PLANNER_SET = typer.Option("", "--planner-set", help="planner settings as key=value pairs, e.g. iterations=2,smoothing=0")


def _seeds(seeds: int) -> list[int]:
    if seeds < 1:
        raise MoleError(f"--seeds must be >= 1, got {seeds}")
    return list(range(seeds))


@app.command()
def oracle(env: str = typer.Option(...), family: str = typer.Option(...), schedule: str = "normal",
           steps: int = 2000, seeds: int = 3, candidates: int | None = None, horizon: int | None = HORIZON_OPT,
           score: str = "shaped", control_dt: float | None = typer.Option(None, "--control-dt"),
           planner: str | None = typer.Option(None, help="rs, cem, mppi or gait [default: the robot's working planner: crawler gait, cheetah cem]"), planner_set: str = PLANNER_SET,
           json_out: Path | None = typer.Option(None, "--json")) -> None:
    """The planner with the true simulator as its model."""
    emit_table([asdict(oracle_episode(env, family, schedule, steps, s, candidates, horizon, score, control_dt,
                                      planner, parse_planner_settings(planner_set)))
           for s in _seeds(seeds)], json_out)


@app.command()
def model(env: str = typer.Option(...), family: str = typer.Option(...), model_file: Path = typer.Option(..., "--model"),
          schedule: str = "normal", steps: int = 2000, seeds: int = 3, candidates: int | None = None,
          horizon: int | None = HORIZON_OPT, score: str = "shaped", precision: str = PRECISION_OPT,
          planner: str | None = typer.Option(None, help="rs, cem, mppi or gait [default: the robot's working planner: crawler gait, cheetah cem]"), planner_set: str = PLANNER_SET,
          json_out: Path | None = typer.Option(None, "--json")) -> None:
    """The planner on a trained model, never adapted."""
    emit_table([asdict(model_episode(env, family, schedule, model_file, steps, s, candidates, horizon, score,
                                     resolve_precision(precision), planner, parse_planner_settings(planner_set)))
           for s in _seeds(seeds)], json_out)


@app.command()
def ranking(env: str = typer.Option(...), family: str = typer.Option(...), model_file: Path = typer.Option(..., "--model"),
            horizon: int | None = HORIZON_OPT, seed: int = 0, states: str = typer.Option("both", help="random, mpc or both"),
            precision: str = PRECISION_OPT, sequences: str = typer.Option("uniform", help="uniform (random actions) or gait (random gaits of the robot's family)"),
            draws: int = typer.Option(1, help="draws of 24 states (held-out seeds seed, seed+1, ...), pooled"),
            adapt: bool = typer.Option(False, "--adapt", help="also rank with the model after one step on the K transitions "
                                       "that led to each state (a prior: its eta and K; a plain model: the online step)"),
            json_out: Path | None = typer.Option(None, "--json")) -> None:
    """Spearman correlation of predicted and true H-step progress (24 states x 256 sequences), from
    states of random-action rollouts and/or of the planner driving the model itself."""
    import tasks
    from mole_cli.io.checkpoint import load_model, training_settings
    from mole_cli.online.methods import PLAIN_ONLINE_LR
    from mole_cli.planning.agent import make_agent

    if states not in ("random", "mpc", "both"):
        raise MoleError(f"unknown --states {states!r}; valid choices: both, mpc, random")
    if draws < 1:
        raise MoleError(f"--draws must be >= 1, got {draws}")
    if sequences not in ("uniform", "gait"):
        raise MoleError(f"unknown --sequences {sequences!r}; valid choices: gait, uniform")
    params, m, meta = load_model(model_file, expect_env=env, expect_family=family)
    trained = training_settings(meta)
    e = tasks.ENVS[env].make(family, heights=trained["heights"])  # observed as the model was trained
    check_planner_family("gait" if sequences == "gait" else "rs", e.action_family())
    lr = trained["inner_lr"] if meta.get("kind") == "prior" else PLAIN_ONLINE_LR
    horizon = working_horizon(env) if horizon is None else horizon
    rows = []
    for kind in (("random", "mpc") if states == "both" else (states,)):
        policy = None
        if kind == "mpc":
            agent = make_agent(m, params, "mbrl", e.action_space.low, e.action_space.high, seed=seed,
                               planner=planner_config(working_planner(env), horizon=horizon,
                                                      precision=resolve_precision(precision)),
                               family=e.action_family())
            policy = lambda obs: agent.act(obs, e.score_fn()).action  # noqa: E731
        corr, after = [], []
        for s in range(seed, seed + draws):
            if adapt:
                drawn = held_out_states_with_recent(e, N_STATES, s, trained["k"], policy=policy)
                b, a = adapted_correlations(e, m, params, drawn, lr, horizon=horizon, seed=s, sequences=sequences)
                corr, after = corr + b, after + a
            else:
                corr += state_correlations(e, m, params, horizon=horizon, seed=s, policy=policy, sequences=sequences)
        rows.append(dict(env=env, family=family, model=str(model_file), horizon=horizon, states=kind, sequences=sequences,
                         n_states=len(corr), **_interval("spearman", corr)))
        if adapt:
            rows[-1].update(adapt_k=trained["k"], adapt_lr=lr if isinstance(lr, float) else "learned",
                            **_interval("spearman_adapted", after),
                            **_interval("adapted_minus_unadapted", np.subtract(after, corr)))
    emit_table(rows, json_out)


def _interval(name: str, per_state: list[float] | np.ndarray) -> dict[str, float]:
    """Mean over states with its bootstrap interval: the states differ in how well any model can
    rank from them, so the interval says how far another draw of states could move the mean."""
    v = np.asarray(per_state, dtype=float)
    ci = bootstrap_mean(v[np.isfinite(v)])  # a state whose true progress does not vary has no rank
    return {name: ci.mean, f"{name}_lo": ci.lo, f"{name}_hi": ci.hi}


@app.command()
def rates(env: str = typer.Option(...), family: str = typer.Option(...), rates: str = "0.05,0.02,0.01",
          transitions: int = 9600, epochs: int = 30, hidden: str = "256,256,256", seed: int = 0,
          horizon: int = PlannerConfig.horizon, json_out: Path | None = typer.Option(None, "--json")) -> None:
    """Control-rate study on random-action data: held-out MSE and ranking correlation per rate."""
    emit_table(rate_study(env, family, [float(r) for r in rates.split(",")], transitions, epochs,
                     tuple(int(h) for h in hidden.split(",")), seed, horizon), json_out)


def main() -> None:
    run_cli(lambda: app(standalone_mode=True))


if __name__ == "__main__":
    main()
