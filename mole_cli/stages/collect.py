"""`mole collect`: rollouts of a family's training tasks written to Parquet, with random actions
or MPC on a model (see :mod:`mole_cli.stages.rollouts`).

MPC on a model collects as meta-training's on-policy iterations do: the model's own training
distribution, observed heights, collection planner and score, and for a prior k-shot adaptation
with its K and η. ``--train-set``, ``--heights`` and ``--planner`` override; the file records what
was used.
"""

from __future__ import annotations

from pathlib import Path

from mole_cli.stages.rollouts import AgentPolicy, collect


def collect_to_parquet(*, env: str, family: str, rollouts: int, steps: int, policy: str,
                       model_path: Path | None, seed: int, out: Path, force: bool, device: str = "cpu",
                       planner: str | None = None, n_candidates: int | None = None, horizon: int | None = None,
                       train_set: str | None = None, heights: str | None = None) -> Path:
    """`mole collect`: write the rollouts to ``out`` (Parquet, one row per transition, with the
    collection's settings in its metadata)."""
    import tasks
    from mole_cli.errors import MoleError
    from mole_cli.io.checkpoint import (
        check_control_rate,
        file_digest,
        load_model,
        training_settings,
    )
    from mole_cli.planning.agent import make_agent
    from mole_cli.planning.gait import check_planner_family
    from mole_cli.planning.planner import planner_config
    from mole_cli.runtime import check_output_file
    from tasks.base import DEFAULT_SCORE, PAPER_HEIGHTS
    from tasks.schedule import PAPER_TRAIN_SET

    if Path(out).suffix.lower() != ".parquet":
        raise MoleError(f"rollouts are written as Parquet; give an --out ending in .parquet, got {out}")
    spec = tasks.ENVS[env]
    environment = spec.make(family)
    trained: dict = dict(train_set=PAPER_TRAIN_SET, heights=PAPER_HEIGHTS)  # random actions: the paper's
    loaded = None
    if policy == "mpc":
        loaded = load_model(model_path, expect_env=env, expect_family=family,
                            expect_obs_dim=environment.observation_space.shape[0],
                            expect_action_dim=environment.action_space.shape[0])
        trained = training_settings(loaded[2])
        check_control_rate(trained, float(spec.env_class.CONTROL_DT), model_path)
    settings = dict(policy=policy, seed=seed, train_set=train_set or trained["train_set"],
                    heights=heights or trained["heights"],
                    planner=(planner or trained["planner"]) if policy == "mpc" else None)
    environment.use_train_set(settings["train_set"])  # unknown names are refused here, before writing
    environment.use_heights(settings["heights"])
    make_policy = None
    if loaded is not None:
        params, model, meta = loaded
        planner_settings = planner_config(settings["planner"], n_candidates=n_candidates, horizon=horizon)
        check_planner_family(settings["planner"], environment.action_family())
        method = "kshot" if meta.get("kind") == "prior" else "mbrl"
        settings.update(model=str(model_path), model_sha256=file_digest(model_path), method=method,
                        score=trained["score"] or DEFAULT_SCORE, horizon=planner_settings.horizon,
                        n_candidates=planner_settings.n_candidates)
        if method == "kshot":
            settings.update(k=trained["k"], lr=trained["inner_lr"])

        def make_policy():
            agent = make_agent(model, params, method, environment.action_space.low,
                               environment.action_space.high, seed=seed, device=device,
                               family=environment.action_family(), planner=planner_settings,
                               k=trained["k"], lr=trained["inner_lr"])
            return AgentPolicy(agent, settings["score"]), agent.observe
    check_output_file(out, force)  # every setting checked first: a refused one writes nothing
    buf, _ = collect(environment, rollouts, steps, seed, make_policy=make_policy, label=f"collect {env}-{family}")
    return buf.save(out, settings={"env": env, "family": family, **settings})
