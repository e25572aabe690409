"""Run `mole trial` with the cheetah's posture weight (and optional pitch barrier) patched."""
import os, sys
import tasks.cheetah as c
pw = float(os.environ.get("PW", c.POSTURE_WEIGHT))
barrier = float(os.environ.get("BARRIER", "0"))  # extra weight on (1 - cos pitch)^2 ... see below
c.POSTURE_WEIGHT = pw
if barrier:
    orig = c.CheetahEnv.shaping
    def shaping(self, obs, action, next_obs, command):
        p = next_obs[..., c.PITCH]
        return pw * (1.0 - p.cos()) + barrier * (p.abs() - float(os.environ.get("PMAX", "0.7"))).clamp(min=0) ** 2
    c.CheetahEnv.shaping = shaping
from mole_cli.cli import app
sys.argv = ["mole"] + sys.argv[1:]
app()
