"""A non-MOLe trial never reads its mixture settings (only methods.Mole builds the mixture): its
recorded mixture {max_components: 5} -> the presets' new mixture, the rest untouched."""
import json, sys
from pathlib import Path
from mole_cli.config import WORKING_MIXTURE
n = 0
for d in map(Path, sys.argv[1:]):
    s = json.loads((d / "summary.json").read_text()); c = json.loads(s["config"])
    assert c["method"] != "mole", d
    assert c["mixture"] == {"max_components": 5}, (d, c["mixture"])
    c["mixture"] = dict(WORKING_MIXTURE)
    s["config"] = json.dumps(c, sort_keys=True)
    (d / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
    (d / "config.json").write_text(json.dumps(c, indent=2, sort_keys=True) + "\n")
    n += 1
print(f"relabelled {n} non-MOLe trials")
