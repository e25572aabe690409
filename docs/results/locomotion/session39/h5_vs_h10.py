"""Each method's return at the cheetah's 5-step horizon against the same method and seeds at 10.

Usage: PYTHONPATH=. python docs/results/locomotion/session39/h5_vs_h10.py H5_RESULTS H10_RESULTS

Both are a motor-malfunction compare's results.parquet. The H = 10 runs are the second edition's
(Intel, bf16), the H = 5 runs this machine's (AMD, fp32): a difference also holds what CPU and
precision change, which mbrl (no online updates) bounds.
"""

import sys

import pandas as pd

from mole_cli.report.claims import paired_rows

h5, h10 = pd.read_parquet(sys.argv[1]), pd.read_parquet(sys.argv[2])
print("| schedule | method | H = 10: return (upright) | H = 5: return (upright) | H5 − H10 (95%, paired) |")
print("|---|---|---|---|---|")
print("\n".join(paired_rows(h10, h5)))
