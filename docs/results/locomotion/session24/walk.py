"""walk.py MODEL STEPS SEED[,SEED...]: the crawler's plain model under its working planner, normal task."""
import sys, json
from dataclasses import asdict
import torch
torch.set_num_threads(1)
from mole_cli.diagnostics.locomotion import model_episode
model, steps, seeds = sys.argv[1], int(sys.argv[2]), [int(s) for s in sys.argv[3].split(",")]
for s in seeds:
    print(json.dumps(asdict(model_episode("crawler", "cripple", "normal", model, steps, s))), flush=True)
