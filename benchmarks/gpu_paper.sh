#!/usr/bin/env bash
# The paper grid on a GPU host: sweeps of both worlds and the robot/human time-ratio
# sweep, each followed by its report where the host has statsmodels (benchmarks/gpu_pack.sh leaves
# it out); the sweep folders, Parquet included (about 10 MB for a 27-cell sweep at N = 1000), come
# back as one archive, split in 15 MiB parts ($OUT/sweeps.tgz.part-*). Here:
#   cat sweeps.tgz.part-* | tar xzf - -C DIR; hrcsim report DIR/NAME
# Run from the repository root; what the image lacks is in .whl/ (benchmarks/gpu_pack.sh).
#   SWEEPS="paper_tables:event:1000 paper_tables_kitting:event:1000" bash benchmarks/gpu_paper.sh
# An item may name a variant and its overrides, comma-separated (no spaces): spec:dyn:n:tag:k=v,k=v, e.g.
#   paper_tables:event:1000:needed:planner.assign_when=needed,planner.assign_lag_s=2.0
set -u
source benchmarks/gpu_env.sh  # the carried packages; $OUT/device.txt
mkdir -p /tmp/sw
t0=$(date +%s)
for item in ${SWEEPS:-paper_tables:event:1000}; do
  # TOTAL_LIMIT (s): no sweep starts after it, so the archive below is always written within the call.
  if [ -n "${TOTAL_LIMIT:-}" ] && [ $(( $(date +%s) - t0 )) -ge "$TOTAL_LIMIT" ]; then
    echo "skipped $item (TOTAL_LIMIT)" | tee -a "$OUT/summary.txt"; continue
  fi
  IFS=: read -r spec dyn n tag ovs <<<"$item"
  name="${spec}_${dyn}_n${n}${tag:+_$tag}"
  IFS=, read -r -a extra <<<"${ovs:-}"
  echo "== $name" | tee -a "$OUT/summary.txt"
  start=$(date +%s.%N)
  timeout "${STEP_LIMIT:-400}" python3 -m hrcsim.cli sweep "sweeps/$spec.yaml" n_humans="$n" dynamics="$dyn" \
    out="/tmp/sw/$name" "${extra[@]}" > "/tmp/sw/$name.log" 2>&1
  rc=$?
  end=$(date +%s.%N)
  echo "$name rc=$rc wall_s=$(python3 -c "print(round($end - $start, 1))")" | tee -a "$OUT/summary.txt"
  if python3 -c "import statsmodels" 2>/dev/null; then
    python3 -m hrcsim.cli report "/tmp/sw/$name" >> "/tmp/sw/$name.log" 2>&1
  fi
  tail -n 3 "/tmp/sw/$name.log" | tee -a "$OUT/summary.txt"
done
# PARQUET=0: the reports and manifests only (a sweep's Parquet is about 10 MB; the device returns 64 MiB).
tar czf - ${PARQUET:+$( [ "$PARQUET" = 0 ] && echo "--exclude=*.parquet")} -C /tmp/sw . | split -b 15m - "$OUT/sweeps.tgz.part-"
