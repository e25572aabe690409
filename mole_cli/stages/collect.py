"""`mole collect`: rollouts of a family's training tasks written to Parquet, with random actions
or MPC on a model (see :mod:`mole_cli.stages.rollouts`)."""

from __future__ import annotations

from pathlib import Path

from mole_cli.stages.rollouts import AgentPolicy, collect


def collect_to_parquet(*, env: str, family: str, rollouts: int, steps: int, policy: str,
                       model_path: Path | None, seed: int, out: Path, force: bool, device: str = "cpu",
                       planner: str = "rs", n_candidates: int | None = None, horizon: int | None = None) -> Path:
    """`mole collect`: write the rollouts to ``out`` (Parquet, one row per transition)."""
    import tasks
    from mole_cli.planning.agent import make_agent
    from mole_cli.planning.gait import check_planner_family
    from mole_cli.planning.planner import planner_config
    from mole_cli.runtime import check_output_file

    planner_config(planner, n_candidates=n_candidates, horizon=horizon)  # refuse bad settings before writing
    check_output_file(out, force)
    spec = tasks.ENVS[env]
    environment = spec.make(family)
    check_planner_family(planner if policy == "mpc" else "rs", environment.action_family())
    make_policy = None
    if policy == "mpc":
        from mole_cli.io.checkpoint import load_model

        params, model, meta = load_model(model_path, expect_env=env, expect_family=family,
                                         expect_obs_dim=environment.observation_space.shape[0],
                                         expect_action_dim=environment.action_space.shape[0])
        method = "kshot" if meta.get("kind") == "prior" else "mbrl"

        def make_policy():
            agent = make_agent(model, params, method, environment.action_space.low,
                               environment.action_space.high, seed=seed, device=device,
                               family=environment.action_family(),
                               planner=planner_config(planner, n_candidates=n_candidates, horizon=horizon))
            return AgentPolicy(agent), agent.observe

    buf, _ = collect(environment, rollouts, steps, seed, make_policy=make_policy, label=f"collect {env}-{family}")
    return buf.save(out)
