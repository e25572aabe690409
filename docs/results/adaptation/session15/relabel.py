"""Bring finished trials' recorded configs to the current trial config, where the only
differences provably do not change the numbers: the mixture cap (a trial whose mixture never
exceeded the cap ran identically; test_a_cap_that_never_binds_changes_nothing) and model paths
whose file digest equals the recorded prior_digest. Anything else: reported, left alone.
Trials over the cap are moved to ARCHIVE to be rerun. Usage: relabel.py OUT ARCHIVE compare-args-json"""
import json, os, shutil, sys
from pathlib import Path
import pyarrow.parquet as pq, pyarrow.compute as pc
from mole_cli.stages.compare import plan_sweep
from mole_cli.io.checkpoint import file_digest

out, archive, args = Path(sys.argv[1]), Path(sys.argv[2]), json.loads(sys.argv[3])
trials = plan_sweep(out=out, **args)
log = []
for t in trials:
    s_path = t.out / "summary.json"
    if not s_path.exists():
        log.append(f"{t.out.name}: not finished"); continue
    s = json.loads(s_path.read_text())
    want, have = json.loads(t.config.to_json()), json.loads(s["config"])
    diff = {k for k in want if want[k] != have.get(k)} | (set(have) - set(want))
    ncomp = pc.max(pq.read_table(t.out / "steps.parquet", columns=["n_components"])["n_components"]).as_py()
    cap = (want.get("mixture") or {}).get("max_components")
    ok = True
    for k in sorted(diff):
        if k == "mixture" and {**have.get("mixture", {}), "max_components": cap} == want["mixture"] and "max_components" not in have.get("mixture", {}):
            if cap is not None and ncomp > cap:
                ok = False; log.append(f"{t.out.name}: {ncomp} components > cap {cap}: archived, to rerun")
        elif k in ("prior", "plain"):
            if file_digest(want[k]) != s["prior_digest"] and k == ("plain" if t.config.method.startswith("mbrl") else "prior"):
                ok = False; log.append(f"{t.out.name}: {k} digest differs: left alone")
        else:
            ok = False; log.append(f"{t.out.name}: {k} differs {have.get(k)!r} -> {want.get(k)!r}: left alone")
    if not diff:
        continue
    if os.environ.get('DRY'):
        log.append(f'  (dry) ok={ok}'); continue
    if ok:
        s["config"] = t.config.to_json()
        s_path.write_text(json.dumps(s, indent=2) + "\n")
        (t.out / "config.json").write_text(json.dumps(want, indent=2, sort_keys=True) + "\n")
        log.append(f"{t.out.name}: relabelled ({', '.join(sorted(diff))}; max components {ncomp})")
    elif any(f"{t.out.name}: {ncomp} components" in l for l in log):
        archive.mkdir(parents=True, exist_ok=True)
        shutil.move(str(t.out), archive / t.out.name)
print("\n".join(log))
