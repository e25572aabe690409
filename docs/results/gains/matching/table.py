"""Markdown table of the replay grid (grid-*.json): one row per setting, both streams side by side.

    python docs/results/gains/matching/table.py > docs/results/gains/matching/table.md
"""

import json
from pathlib import Path

BASE = "max_components=5,score_window=4,active_rule=posterior"
here = Path(__file__).parent
rows: dict[str, dict[str, dict]] = {}
for path in sorted(here.glob("grid-*.json")):
    for r in json.loads(path.read_text()):
        items = [s for s in r["settings"].split(",") if s not in BASE.split(",")]
        if "crp_window=None" in items:  # the forget rule means nothing without a window
            items = [s for s in items if not s.startswith("crp_forget")]
        key = ", ".join(sorted(items))
        rows.setdefault(key, {})[r["run"][-2:]] = r
print("| settings (beyond the preset's cap 5, score window 4, MAP planning) | s3: matching / components / switches | s4: matching / components / switches | prequential loss s3 / s4 |")
print("|---|---|---|---|")
for key, by in sorted(rows.items(), key=lambda kv: -min(r["matching"] for r in kv[1].values())):
    cells = [f"{by[s]['matching']:.3f} / {by[s]['components']} / {by[s]['switches']}" if s in by else "–" for s in ("s3", "s4")]
    loss = " / ".join(f"{by[s]['preq_loss']:.3f}" for s in ("s3", "s4") if s in by)
    print(f"| `{key}` | {cells[0]} | {cells[1]} | {loss} |")
