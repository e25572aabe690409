"""diagnostics.adaptation closed-loop: trials in parallel give the numbers of one process."""

import subprocess
import sys

from mole_cli.diagnostics.adaptation import closed_loop
from mole_cli.stages.models import shipped_model


def test_parallel_closed_loop_matches_one_process():
    prior = shipped_model("cheetah", "malfunction", "prior")
    one = closed_loop("cheetah", "malfunction", prior, n_tasks=1, seeds=2, steps=12, precision="fp32", workers=1)
    two = closed_loop("cheetah", "malfunction", prior, n_tasks=1, seeds=2, steps=12, precision="fp32", workers=2)
    assert [(r["seed"], r["variant"]) for r in one] == [(0, "kshot"), (0, "unadapted"), (1, "kshot"), (1, "unadapted")]
    assert one == two
    assert one[0]["ret"] != one[2]["ret"]  # the seed matters: the comparison above is not vacuous


def _closed_loop_cli(*extra: str) -> subprocess.CompletedProcess:
    prior = shipped_model("cheetah", "malfunction", "prior")
    return subprocess.run([sys.executable, "-m", "mole_cli.diagnostics.adaptation", "closed-loop", "--env", "cheetah",
                           "--family", "malfunction", "--prior", str(prior), *extra], capture_output=True, text=True)


def test_zero_workers_is_a_one_line_error():
    out = _closed_loop_cli("--workers", "0")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == ["error: --workers must be at least 1, got 0"]


def _threads() -> int:
    import torch

    return torch.get_num_threads()


def test_a_worker_runs_one_torch_thread():
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from mole_cli.diagnostics.adaptation import _one_thread

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_one_thread) as pool:
        assert pool.submit(_threads).result() == 1


def test_closed_loop_k_sets_the_window_and_the_warm_up():
    from mole_cli.diagnostics.adaptation import closed_loop_trial

    prior = shipped_model("cheetah", "malfunction", "prior")
    own = closed_loop_trial("cheetah", "malfunction", prior, 0, 0, "kshot", steps=8, precision="fp32")
    wide = closed_loop_trial("cheetah", "malfunction", prior, 0, 0, "kshot", steps=8, precision="fp32", k=96)
    assert own["k"] == 64 and wide["k"] == 96  # the prior's K unless given
    assert own["ret"] != wide["ret"]  # a longer warm-up starts the trial elsewhere


def test_closed_loop_adapt_gains_changes_kshot_only():
    from mole_cli.diagnostics.adaptation import closed_loop_trial

    prior = shipped_model("cheetah", "malfunction", "prior")
    args = ("cheetah", "malfunction", prior, 0, 0)
    network = closed_loop_trial(*args, "kshot", steps=6, precision="fp32")
    gains = closed_loop_trial(*args, "kshot", steps=6, precision="fp32", adapt="gains")
    assert (network["adapt"], gains["adapt"]) == ("network", "gains")
    assert gains["ret"] != network["ret"]  # the gains' steps plan with other parameters
    # The unadapted prior takes no step whatever --adapt says.
    still = closed_loop_trial(*args, "unadapted", steps=6, precision="fp32", adapt="gains")
    assert still == {**closed_loop_trial(*args, "unadapted", steps=6, precision="fp32"), "adapt": "network"}


def test_unknown_adapt_is_a_one_line_error():
    out = _closed_loop_cli("--adapt", "legs")
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1 and "gains" in out.stderr


def test_gain_ratios_step_the_gains_of_both_models():
    import torch

    from mole_cli.diagnostics.adaptation import _gain_ratios
    from tests.test_action_gain import model_and_params, reversed_plant

    model, params = model_and_params()
    plain_model, plain = model_and_params(seed=1)
    data = reversed_plant(model, params, torch.tensor([-1.0, 0.0, 0.5]), n=32 * 24)
    windows = type(data)(*(t.reshape(24, 32, -1) for t in (data.obs, data.action, data.next_obs)))  # K = M = 16
    row = _gain_ratios(model, params, plain_model, plain, windows, 16, 16, 0.01, "gains", 100.0, [1.0, 3.0], {})
    assert row["step_ratio"] < 0.9  # the prior's network made the data: its gains alone explain it
    assert row["prior_vs_plain"] == row["prior_post"] / row["plain_post"] and row["mean_rollout_return"] == 2.0
    still = _gain_ratios(model, params, plain_model, plain, windows, 16, 16, 0.01, "gains", 1e-9, [1.0], {})
    assert abs(still["step_ratio"] - 1) < 1e-6 and still["prior_pre"] == row["prior_pre"]
