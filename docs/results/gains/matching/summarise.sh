#!/usr/bin/env bash
# The closed-loop table of gains.md (session 21), from the kept results.parquet files.
G=docs/results/gains; M=$G/matching/closed-loop
python $G/matching/summarise.py \
  "mole, detecting mixture=mole:$M/detect/results.parquet" \
  "mole, preset mixture=mole:$G/alternate500/results.parquet,$M/preset-mixture-s3-s4/results.parquet" \
  "continued=continued:$G/alternate500/results.parquet,$M/baselines/continued-s3-s4.parquet" \
  "kshot=kshot:$G/alternate500-kshot/results.parquet,$M/baselines/kshot-s2-s4.parquet"
