#!/bin/bash
# the 6 runs of results/training/safety-in-loop: both arms of a seed side by side, seeds in
# turn; FROZEN (optional) is a folder holding a copy of the mjcorridor package to run
repo="$(cd "$(dirname "$0")/../.." && pwd)"
cd "${FROZEN:-$repo}"
for seed in 0 1 2; do
  for arm in none cbf; do
    nice -n 10 "$repo/.venv/bin/python" -m mjcorridor train --corridors 2 --num-worlds 64 \
      --num-uavs 5 --total-steps 327680 --sync --threads 1 --backend numba --safety $arm \
      --seed $seed --validate-every 10 --validate-episodes 50 --checkpoint-every 0 \
      --no-progress --out "$repo/runs/safety-in-loop/$arm-seed$seed" \
      > "$repo/runs/safety-in-loop/$arm-seed$seed.log" 2>&1 &
  done
  wait
done
echo done > "$repo/runs/safety-in-loop/ALL_DONE"
