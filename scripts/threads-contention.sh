#!/usr/bin/env bash
# Torch threads under contention: ms per trial step of a short k-shot cheetah trial (shipped
# prior, the presets' CEM, bf16) with --threads 1, --threads 2 and the default, on an idle machine
# and beside one busy process (a 2-thread torch matmul loop). Rounds alternate A B A B (idle,
# busy, ...); within a round the thread settings rotate. Prints one line per run, then medians.
# Usage: scripts/threads-contention.sh [ROUNDS] [STEPS]   (run nothing else meanwhile)
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/python - "${1:-2}" "${2:-150}" <<'PY'
import json, os, statistics, subprocess, sys, tempfile, time

rounds, steps = int(sys.argv[1]), int(sys.argv[2])
out = tempfile.mkdtemp()
env = {k: v for k, v in os.environ.items() if k != "MOLE_THREADS"} | {"MOLE_QUIET": "1"}
BUSY = "import torch; torch.set_num_threads(2); a = torch.randn(1024, 1024)\nwhile True: a @ a"


def trial(threads: str) -> float:
    cmd = [".venv/bin/mole", "trial", "--env", "cheetah", "--schedule", "normal", "--method", "kshot",
           "--steps", str(steps), "--precision", "bf16", "--preset", "full", "--out", f"{out}/run", "--force",
           "--json"] + ([] if threads == "default" else ["--threads", threads])
    summary = json.loads(subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout)
    return 1e3 * summary["wall_s"] / summary["steps"]


rows = []
settings = ["1", "2", "default"]
for r in range(rounds):
    for cond in ("idle", "busy"):
        busy = subprocess.Popen([sys.executable, "-c", BUSY]) if cond == "busy" else None
        time.sleep(2 if busy else 0.5)
        try:
            for i in range(3):
                t = settings[(i + r) % 3]
                ms = trial(t)
                rows.append((cond, t, ms))
                print(f"{cond} threads={t}: {ms:.1f} ms/step", flush=True)
        finally:
            if busy:
                busy.kill()
                busy.wait()
print("medians (ms/step):")
for cond in ("idle", "busy"):
    med = {t: statistics.median(ms for c, tt, ms in rows if c == cond and tt == t) for t in settings}
    best = min(med.values())
    print(f"{cond}: threads 1 {med['1']:.1f}, threads 2 {med['2']:.1f}, default {med['default']:.1f} "
          f"(default / best {med['default'] / best:.2f})")
PY
