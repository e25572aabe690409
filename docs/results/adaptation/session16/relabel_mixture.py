"""Spell out a finished MOLe trial's mixture (and, for MOLe, the unused plain-model path) in its
recorded config, where the new spelling provably runs the same trial:
  --paper DIRS: mixture {max_components: 5} -> the paper's E step spelled out
                (MixtureConfig(**new) == MixtureConfig(max_components=5), checked);
  --plain PATH DIRS: a MOLe trial's recorded plain path '' -> PATH (MOLe never loads it)."""
import json, sys
from pathlib import Path
from mole_cli.online.mixture import MixtureConfig

PAPER = dict(max_components=5, score_window=None, sigma2=1.0, crp_window=None, active_rule="loss")
mode = sys.argv[1]
if mode == "--paper":
    dirs = sys.argv[2:]
    assert MixtureConfig(**PAPER) == MixtureConfig(max_components=5)
else:
    plain, dirs = sys.argv[2], sys.argv[3:]
for d in map(Path, dirs):
    s = json.loads((d / "summary.json").read_text()); c = json.loads(s["config"])
    assert c["method"] == "mole", d
    if mode == "--paper":
        assert c["mixture"] == {"max_components": 5}, (d, c["mixture"])
        c["mixture"] = PAPER
    else:
        assert c["plain"] == "", (d, c["plain"])
        c["plain"] = plain
    s["config"] = json.dumps(c, sort_keys=True)
    (d / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
    (d / "config.json").write_text(json.dumps(c, indent=2, sort_keys=True) + "\n")
    print(f"{d.name}: relabelled ({mode})")
