#!/usr/bin/env bash
# The closed-loop table of gains.md (session 22), from the kept results.parquet files.
G=docs/results/gains; M=$G/matching/closed-loop
python $G/matching/summarise.py \
  "mole, detecting mixture, from the change=mole:$M/from-change/results.parquet" \
  "mole, detecting mixture (session 21)=mole:$M/detect/results.parquet" \
  "continued=continued:$G/alternate500/results.parquet,$M/baselines/continued-s3-s4.parquet,$M/baselines/continued-s5-s7.parquet"
