"""Spell out a finished trial's mixture (or its unused plain-model path) in its
recorded config, where the new spelling provably runs the same trial:
  --paper DIRS: mixture {max_components: 5} -> the paper's E step spelled out
                (MixtureConfig(**new) == MixtureConfig(max_components=5), checked);
  --plain PATH DIRS: a MOLe trial's recorded plain path '' -> PATH (MOLe never loads it);
  --plain '' DIRS: the reverse, PATH -> '' (the `paper` variant's trials, taken from main runs
                that record the plain model, now in a MOLe-only sweep that records none; and the
                MOLe / k-shot / continued trials copied into runs/checks/alt500-seeds5-9);
  --crp-none DIRS: a mixture without crp_window -> crp_window None, the default it ran with
                (the `propose5` variant's trials, now merged over a preset that sets it)."""
import json, sys
from pathlib import Path
from mole_cli.online.mixture import MixtureConfig

PAPER = dict(max_components=5, score_window=None, sigma2=1.0, crp_window=None, active_rule="loss")
mode = sys.argv[1]
if mode in ("--paper", "--crp-none"):
    dirs = sys.argv[2:]
    assert MixtureConfig(**PAPER) == MixtureConfig(max_components=5)
    assert MixtureConfig().crp_window is None
else:
    plain, dirs = sys.argv[2], sys.argv[3:]
for d in map(Path, dirs):
    s = json.loads((d / "summary.json").read_text()); c = json.loads(s["config"])
    if mode == "--paper":
        assert c["method"] == "mole" and c["mixture"] == {"max_components": 5}, (d, c["mixture"])
        c["mixture"] = PAPER
    elif mode == "--crp-none":
        assert c["method"] == "mole" and "crp_window" not in c["mixture"], (d, c["mixture"])
        c["mixture"]["crp_window"] = None
    else:
        assert c["method"] in ("mole", "kshot", "continued"), d  # none of them loads the plain model
        assert (c["plain"] == "") != (plain == ""), (d, c["plain"])
        c["plain"] = plain
    s["config"] = json.dumps(c, sort_keys=True)
    (d / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
    (d / "config.json").write_text(json.dumps(c, indent=2, sort_keys=True) + "\n")
    print(f"{d.name}: relabelled ({mode})")
