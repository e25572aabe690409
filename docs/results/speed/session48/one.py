import sys, statistics, time
sys.argv = sys.argv[:1]
exec(open("docs/results/speed/session48/threads.py").read().split("print(\"meta_batch\"")[0])
torch.set_num_threads(1)
fns = {"plan": plan, "meta": meta, "plain": plain}
for f in fns.values(): f()
times = {k: [] for k in fns}
for r in range(15):
    for k, f in fns.items():
        t0 = time.perf_counter(); f(); times[k].append(1e3 * (time.perf_counter() - t0))
print({k: round(statistics.median(v), 2) for k, v in times.items()})
