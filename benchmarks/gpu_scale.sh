#!/usr/bin/env bash
# Issue 16, target 2: one cell of 100,000 and one of 1,000,000 humans with dynamics=mjx, streamed to
# Parquet, on one GPU host: the command, wall time, the time split (stepping / planning / transfer /
# compile / rest), peak RSS, and an RSS trace over the run (memory flat in N), into $OUT.
# Run from the repository root; what the image lacks is in .whl/ (benchmarks/gpu_pack.sh).
#   bash benchmarks/gpu_scale.sh                         # SIZES="100000 1000000"
#   SIZES=2000 PY=.venv/bin/python bash benchmarks/gpu_scale.sh   # a small try (any machine, CPU too)
# Env: SIZES (humans per cell), BATCH (batch_size, default 16384), PROCS (solver.processes, default
# nproc), T_CELL (seconds per cell before it is cut, default 1200), EXTRA (more overrides),
# PY (python, default python3), OUT (default /tmp/out), WORK (cell folders, default /tmp/scale).
set -u
PY=${PY:-python3}
source benchmarks/gpu_env.sh  # the carried packages (if any); $OUT/device.txt
WORK=${WORK:-/tmp/scale}
mkdir -p "$WORK"
P=${PROCS:-$(nproc)}

# rss_trace PID FILE: every 2 s, seconds since start and the summed RSS (kB) of PID and its children
# (the planning workers), until PID ends.
rss_trace() { local pid=$1 file=$2 t0; t0=$(date +%s)
  echo -e "t_s\trss_main_kB\trss_all_kB" > "$file"
  while kill -0 "$pid" 2>/dev/null; do
    local pids main all
    pids="$pid $(pgrep -P "$pid" | tr '\n' ' ')"
    for c in $(pgrep -P "$pid"); do pids="$pids $(pgrep -P "$c" | tr '\n' ' ')"; done
    main=$(ps -o rss= -p "$pid" 2>/dev/null | tr -d ' ')
    all=$(ps -o rss= -p "$(echo $pids | tr ' ' ',')" 2>/dev/null | awk '{s+=$1} END {print s+0}')
    echo -e "$(( $(date +%s) - t0 ))\t${main:-0}\t${all:-0}" >> "$file"
    sleep 2
  done; }

for n in ${SIZES:-100000 1000000}; do
  cell="$WORK/cell_$n"
  rm -rf "$cell"
  cmd=($PY -m hrcsim.cli run n_humans=$n dynamics=mjx human.p_follow=0.6 human.p_error=0.4
       solver.processes=$P batch_size=${BATCH:-16384} quiet=true out=$cell ${EXTRA:-})
  echo "== N=$n: ${cmd[*]}" | tee -a "$OUT/summary.txt"
  if [ -x /usr/bin/time ]; then
    timeout "${T_CELL:-1200}" /usr/bin/time -v "${cmd[@]}" > "$OUT/cell_$n.log" 2>&1 &
  else
    timeout "${T_CELL:-1200}" "${cmd[@]}" > "$OUT/cell_$n.log" 2>&1 &
  fi
  job=$!
  sleep 1
  rss_trace "$(pgrep -n -f "n_humans=$n dynamics=mjx" || echo $job)" "$OUT/rss_$n.tsv" &
  tracer=$!
  wait $job; rc=$?
  wait $tracer 2>/dev/null
  {
    echo "rc=$rc"
    grep -E "^ *wall |episodes/s|status:|health:" "$OUT/cell_$n.log" | tail -n 4
    grep -E "Elapsed \(wall clock\)|Maximum resident set size|User time|System time|Percent of CPU" "$OUT/cell_$n.log"
    $PY - "$cell" "$OUT/rss_$n.tsv" <<'EOF'
import json, sys
from pathlib import Path
cell, trace = Path(sys.argv[1]), Path(sys.argv[2])
m = cell / "manifest.json"
if m.exists():
    doc = json.loads(m.read_text())
    print("timing", json.dumps(doc.get("timing")), "| sharding", json.dumps(doc.get("sharding")))
    print("health", json.dumps(doc.get("health")))
rows = [l.split("\t") for l in trace.read_text().splitlines()[1:] if l.strip()]
if rows:
    all_kb = [int(r[2]) for r in rows]
    half = len(all_kb) // 2
    print(f"rss trace: {len(rows)} samples; peak {max(all_kb) / 1024:.0f} MB (main + workers); "
          f"peak of the first half {max(all_kb[:half] or all_kb) / 1024:.0f} MB, of the second half "
          f"{max(all_kb[half:]) / 1024:.0f} MB")
for f in ("episodes", "trajectories", "actions"):
    p = cell / f"{f}.parquet"
    if p.exists():
        print(f"{f}.parquet {p.stat().st_size / 1e6:.1f} MB")
EOF
  } | tee -a "$OUT/summary.txt"
  cp "$cell/manifest.json" "$OUT/manifest_$n.json" 2>/dev/null
done
