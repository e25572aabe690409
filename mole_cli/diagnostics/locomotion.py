"""Does the robot locomote under the planner? Three measurements, each printed as one table row.

``oracle``   MPC (``--planner``, default the presets' CEM) with the *true simulator* as its model
             (``mujoco.rollout`` of every candidate from the current physics state, scored by the
             env's own planner score on the true next observations): the ceiling any learned
             model can reach.
``model``    the same planner on a trained model file (a plain model, fixed; a prior, unadapted).
``ranking``  model quality where planning needs it: Spearman correlation between the model's
             predicted and the true H-step forward progress of 256 random action sequences,
             averaged over 24 states of held-out random-action rollouts (training tasks).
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
N_STATES = 24
N_SEQUENCES = 256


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


def com_xy(env, obs: np.ndarray) -> np.ndarray:
    """The whole robot's centre of mass in the ground plane. Shapes: (..., S) -> (..., 2)."""
    names = list(env.obs_names)
    y = obs[..., names.index("com_y")] if "com_y" in names else np.zeros(obs.shape[:-1])
    return np.stack([obs[..., names.index("com_x")], y], axis=-1)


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
    from mole_cli.io.checkpoint import load_model
    from mole_cli.planning.agent import make_agent
    from mole_cli.planning.planner import planner_config

    env = tasks.ENVS[env_name].make(family, schedule, max_steps=steps)
    params, model, meta = load_model(model_path, expect_env=env_name, expect_family=family,
                                     expect_obs_dim=env.observation_space.shape[0],
                                     expect_action_dim=env.action_space.shape[0])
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


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def held_out_states(env, n_states: int, seed: int, rollout_steps: int = 300, burn_in: int = 50,
                    policy: Callable[[np.ndarray], np.ndarray] | None = None):
    """(physics state, obs, task) at random times of rollouts under training tasks, with uniform
    random actions or with ``policy(obs) -> action`` (e.g. the planner on the model itself)."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n_states:
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        stop = int(rng.integers(burn_in, rollout_steps))
        for _ in range(stop):
            action = policy(obs) if policy else rng.uniform(env.action_space.low, env.action_space.high)
            obs, *_ = env.step(action)
        state = np.empty(mujoco.mj_stateSize(env.model, spec))
        mujoco.mj_getState(env.model, env.data, state, spec)
        out.append((state, obs, env.task))
    return out


def ranking_correlation(env, model, params, n_states: int = N_STATES, n_sequences: int = N_SEQUENCES,
                        horizon: int = PlannerConfig.horizon, seed: int = 0,
                        policy: Callable[[np.ndarray], np.ndarray] | None = None, sequences: str = "uniform") -> float:
    """Mean over held-out states of ``state_correlations``."""
    return float(np.nanmean(state_correlations(env, model, params, n_states, n_sequences, horizon, seed,
                                               policy, sequences)))


def state_correlations(env, model, params, n_states: int = N_STATES, n_sequences: int = N_SEQUENCES,
                       horizon: int = PlannerConfig.horizon, seed: int = 0,
                       policy: Callable[[np.ndarray], np.ndarray] | None = None,
                       sequences: str = "uniform", states: list | None = None) -> list[float]:
    """Per held-out state, Spearman(predicted, true H-step forward progress of the centre of mass
    along the heading) over ``n_sequences`` random action sequences: uniform in the action box, or
    (``gait``) gaits of the robot's family, uniform in its box, from a random phase. States come
    from random-action rollouts, or from rollouts of ``policy``, or are given: ``states``, a list of
    (physics state, obs, task) as ``held_out_states`` returns, taken in ``env``'s current model."""
    import mujoco
    from mujoco import rollout

    rng = np.random.default_rng(seed + 1)
    m, fs = env.model, env.frame_skip
    scratch = [mujoco.MjData(m)]
    corr = []
    for state, obs, task in states if states is not None else held_out_states(env, n_states, seed, policy=policy):
        env.apply_task(task)  # the rollout model carries the task (crippled gears); ctrl maps the rest
        heading = float(task.command.get("heading", 0.0))
        if sequences == "gait":
            fam = env.action_family()
            p = rng.uniform(fam.low.numpy(), fam.high.numpy(), (n_sequences, len(fam.names)))
            actions = fam.sequences(torch.as_tensor(p), rng.uniform(0, 2 * math.pi), horizon).transpose(0, 1).double().numpy()
        else:
            actions = rng.uniform(env.action_space.low, env.action_space.high, (n_sequences, horizon, env.action_space.shape[0]))
        ctrl = np.repeat(env.ctrl(actions), fs, axis=1)
        ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        states, sensors = rollout.rollout(m, scratch, state[None], ctrl)
        nq, nv = m.nq, m.nv
        last = horizon * fs - 1
        final = env.observe_states(states[:, last, 1:1 + nq], states[:, last, 1 + nq:1 + nq + nv],
                                   sensors[:, horizon * fs])
        direction = np.array([math.cos(heading), math.sin(heading)])
        true = (com_xy(env, final) - com_xy(env, obs)) @ direction
        with torch.no_grad():
            s = torch.as_tensor(obs, dtype=torch.float32).expand(n_sequences, -1)
            a = torch.as_tensor(actions, dtype=torch.float32)
            for h in range(horizon):
                s = model.predict(params, s, a[:, h])
        pred = (com_xy(env, s.double().numpy()) - com_xy(env, obs)) @ direction
        corr.append(_spearman(pred, true))
    return corr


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
            json_out: Path | None = typer.Option(None, "--json")) -> None:
    """Spearman correlation of predicted and true H-step progress (24 states x 256 sequences), from
    states of random-action rollouts and/or of the planner driving the model itself."""
    import tasks
    from mole_cli.io.checkpoint import load_model
    from mole_cli.planning.agent import make_agent

    if states not in ("random", "mpc", "both"):
        raise MoleError(f"unknown --states {states!r}; valid choices: both, mpc, random")
    e = tasks.ENVS[env].make(family)
    if sequences not in ("uniform", "gait"):
        raise MoleError(f"unknown --sequences {sequences!r}; valid choices: gait, uniform")
    check_planner_family("gait" if sequences == "gait" else "rs", e.action_family())
    params, m, _ = load_model(model_file, expect_env=env, expect_family=family)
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
        corr = np.asarray(state_correlations(e, m, params, horizon=horizon, seed=seed, policy=policy,
                                             sequences=sequences))
        # The states differ in how well any model can rank from them: an interval over them says
        # how far another draw of 24 states could move the mean.
        ci = bootstrap_mean(corr[np.isfinite(corr)])
        rows.append(dict(env=env, family=family, model=str(model_file), horizon=horizon, states=kind, sequences=sequences,
                         spearman=ci.mean, spearman_lo=ci.lo, spearman_hi=ci.hi))
    emit_table(rows, json_out)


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
