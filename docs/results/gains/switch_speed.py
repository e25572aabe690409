"""How many steps after a switch to sign-negative the gains need, by K and step size (offline replay
of a recorded trial's transitions, continued-style gains updates from g = 1, 200 steps before it).

    python docs/results/gains/switch_speed.py docs/results/gains/alternate500-k64-stopped/mole-s1/run.mcap 500
"""
import sys, json, math
import numpy as np, torch
from mcap.stream_reader import StreamReader
from mole_cli.io.checkpoint import load_model
from mole_cli.learning import functional as fn
from mole_cli.learning.action_gain import GAIN, adaptation
from mole_cli.learning.transitions import Transitions
torch.set_num_threads(1)
f = sys.argv[1]; switch = int(sys.argv[2]) if len(sys.argv) > 2 else 500
chans = {}; obs = []; act = []
try:
    for rec in StreamReader(open(f, 'rb')).records:
        t = type(rec).__name__
        if t == 'Channel': chans[rec.id] = rec.topic
        if t == 'Message' and chans.get(rec.channel_id) == '/mole/step':
            d = json.loads(rec.data); obs.append(d['obs']); act.append(d['action'])
except Exception: pass
obs = torch.tensor(obs, dtype=torch.float32); act = torch.tensor(act, dtype=torch.float32)
params, model, _ = load_model('mole_cli/priors/cheetah-malfunction/prior.safetensors')
for K in (16, 32, 64):
    for lr in (1.0, 3.0, 10.0):
        ad = adaptation(model, params, 'gains', 0.1, lr); p = ad.init; first = {}
        trace = []
        for s in range(switch - 200, switch + 60):
            p = fn.sgd_step(ad.loss_fn, p, Transitions(obs[s-K:s], act[s-K:s], obs[s-K+1:s+1]), lr)
            g = float(p[GAIN].mean())
            if s == switch - 1: before = [round(float(v), 2) for v in p[GAIN]]
            for thr in (0.5, 0.0, -0.5):
                if s >= switch and g < thr and thr not in first: first[thr] = s - switch
        print(f'K={K:3d} lr={lr:5.1f} g before switch {before}  steps after switch until mean g < 0.5 / 0 / -0.5: '
              f'{first.get(0.5)} / {first.get(0.0)} / {first.get(-0.5)}', flush=True)
