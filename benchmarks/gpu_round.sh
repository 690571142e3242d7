#!/usr/bin/env bash
# hrcsim on one GPU machine, in one call: mjx vs event throughput at growing N (one cell),
# the 27-cell mjx/event cross-check at N_XCHECK per cell, the 27-cell study with dynamics=mjx
# at N_STUDY per cell, and one cell of N_CELL humans with dynamics=mjx. Each phase runs only if
# its variable is set and is cut at its T_* seconds, so that the call ends inside its limit.
# Run from the repository root; what the image lacks is in .whl/ (benchmarks/gpu_pack.sh).
#   SIZES=1024,4096,16384 N_XCHECK=200 bash benchmarks/gpu_round.sh
set -u
source benchmarks/gpu_env.sh  # the carried packages; $OUT/device.txt
P=$(nproc)
# timed LABEL CMD...: wall time and peak RSS (GNU time where the image has it, else bash time).
timed() { local label=$1; shift
  if [ -x /usr/bin/time ]; then /usr/bin/time -f "$label wall %e s, peak RSS %M KB" "$@"
  else local TIMEFORMAT="$label wall %R s"; time "$@"; fi; }
if [ -n "${SIZES:-}" ]; then
  timeout "${T_SCALING:-300}" python3 -m benchmarks run --sizes "$SIZES" --dynamics event,mjx --population cell \
    --one-batch --repeats 1 --set solver.processes=$P --out "$OUT/mjx_vs_event_gpu.json" > "$OUT/scaling.txt" 2>&1
  echo "scaling rc=$?" >> "$OUT/scaling.txt"
fi
if [ -n "${N_XCHECK:-}" ]; then
  # event_nominal: the event backend with dynamics.kinematics=nominal (the planner's times exactly)
  for dyn in ${XCHECK_DYNS:-event mjx}; do
    case $dyn in event_nominal) ov="dynamics=event dynamics.kinematics=nominal";; *) ov="dynamics=$dyn";; esac
    { timed "xcheck $dyn" timeout "${T_XCHECK:-200}" python3 -m hrcsim.cli study \
        n_humans=$N_XCHECK $ov solver.processes=$P batch_size=8192 quiet=true out=/tmp/x_$dyn
      echo "xcheck $dyn rc=$?"; } >> "$OUT/xcheck.txt" 2>&1
    cp /tmp/x_$dyn/episodes.parquet "$OUT/xcheck_${dyn}.parquet" 2>/dev/null
  done
  if [ -f /tmp/x_event/episodes.parquet ] && [ -f /tmp/x_mjx/episodes.parquet ]; then
    python3 -m benchmarks xcheck /tmp/x_event /tmp/x_mjx --out "$OUT/xcheck.json" >> "$OUT/xcheck.txt" 2>&1
  fi
fi
if [ -n "${N_STUDY:-}" ]; then
  { timed "study mjx" timeout "${T_STUDY:-300}" python3 -m hrcsim.cli study \
      n_humans=$N_STUDY dynamics=mjx solver.processes=$P batch_size=27000 quiet=true out=/tmp/study
    echo "study rc=$?"; } > "$OUT/study_mjx.txt" 2>&1
fi
if [ -n "${N_CELL:-}" ]; then
  { timed "cell mjx" timeout "${T_CELL:-300}" python3 -m hrcsim.cli run \
      n_humans=$N_CELL dynamics=mjx human.p_follow=0.6 human.p_error=0.4 solver.processes=$P \
      batch_size=${CELL_BATCH:-16384} out=/tmp/cell
    echo "cell rc=$?"; } > "$OUT/cell_mjx.txt" 2>&1
fi
