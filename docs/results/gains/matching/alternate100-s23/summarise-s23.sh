#!/usr/bin/env bash
# The closed-loop tables of gains.md (session 23), from the kept results.parquet files.
G=docs/results/gains; M=$G/matching/closed-loop; S=$G/matching/alternate100-s23
echo "## alternate100"
python $S/summarise.py $M/alternate100/results.parquet $S/results-alternate100.parquet
echo; echo "## alternate500"
python $S/summarise.py $M/from-change/results.parquet $G/alternate500/results.parquet:continued \
  $M/baselines/continued-s3-s4.parquet $M/baselines/continued-s5-s7.parquet $M/baselines/kshot-s2-s4.parquet \
  $G/alternate500-kshot/results.parquet $S/results-alternate500-plain.parquet
