"""RS bf16 plan time: the current forward vs the last layer's width padded to 32; and without
fp32 re-scoring. Interleaved rounds, medians."""
import statistics, sys, time
import torch
import tasks
from mole_cli.io.checkpoint import load_model
from mole_cli.planning import forward as fw
from mole_cli.planning.planner import PlannerConfig, make_planner
from mole_cli.runtime import configure_cpu

configure_cpu(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
params, model, _ = load_model("mole_cli/priors/cheetah-malfunction/prior.safetensors")
env = tasks.ENVS["cheetah"].make("malfunction", "normal")
obs, _ = env.reset(seed=0)
obs = torch.as_tensor(obs, dtype=torch.float32)
score = env.score_fn("shaped")


class PaddedLast(fw.PlanningForward):
    def _bind_bf16(self, params):
        dtype = torch.bfloat16
        n_layers = len(params) // 2
        norm = self.model.normaliser
        mats = []
        for i in range(n_layers):
            weight, bias = params[f"l{i}.weight"].detach(), params[f"l{i}.bias"].detach()
            n_out, n_in = weight.shape
            last = i == n_layers - 1
            if last:
                weight, bias = weight * norm.out_std[:, None], bias * norm.out_std + norm.out_mean
            mat = torch.zeros(fw._padded(n_in + 1), fw._padded(n_out) if last else fw._padded(n_out + 1), dtype=dtype)
            mat[:n_in, :n_out] = weight.t()
            mat[n_in, :n_out] = bias
            if not last:
                mat[n_in, n_out] = 1.0
            mats.append(mat)
        n_in0 = params["l0.weight"].shape[1]
        n_obs = params[f"l{n_layers - 1}.weight"].shape[0]
        model, buffers = self.model, self._buffers

        def predict(obs, action):
            rows = obs.shape[0]
            x = buffers.get(("input", rows, dtype))
            if x is None:
                x = buffers[("input", rows, dtype)] = torch.zeros(rows, mats[0].shape[0], dtype=dtype)
                x[:, n_in0] = 1.0
            x[:, :n_in0].copy_(model.network_input(obs, action))
            for i, mat in enumerate(mats):
                key = (i, rows, dtype)
                out = buffers.get(key)
                if out is None:
                    out = buffers[key] = torch.empty(rows, mat.shape[1], dtype=dtype)
                x = torch.mm(x, mat, out=out)
                if i < n_layers - 1:
                    x.view(torch.int16).clamp_min_(0)
            return obs + x[:, :n_obs]
        return predict


variants = {}
for name, cls, rescore in (("current", fw.PlanningForward, 16), ("padded-last", PaddedLast, 16), ("no-rescore", fw.PlanningForward, 0)):
    f = cls(model)
    planner = make_planner(PlannerConfig(1000, 10, "bf16", rescore), env.action_space.low, env.action_space.high, seed=0)
    variants[name] = (f, planner)
ref = fw.PlanningForward(model)
times = {k: [] for k in variants}
same = 0
for rnd in range(int(sys.argv[2]) if len(sys.argv) > 2 else 30):
    for name, (f, planner) in variants.items():
        t0 = time.perf_counter()
        planner.plan(f.bind(params, "bf16"), score, obs, predict_fp32=ref.bind(params, "fp32"))
        times[name].append((time.perf_counter() - t0) * 1e3)
print({k: round(statistics.median(v[3:]), 2) for k, v in times.items()})
# the padded forward predicts the same numbers as the current one
a = fw.PlanningForward(model).bind(params, "bf16"); b = PaddedLast(model).bind(params, "bf16")
o = obs.expand(1000, -1).clone(); act = torch.rand(1000, 6) * 2 - 1
print("max |padded - current|:", float((a(o, act) - b(o, act)).abs().max()))
