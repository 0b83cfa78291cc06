#!/usr/bin/env bash
# The GPU runs of one session, started together on one GPU machine that holds them for a fixed time.
#
#   tools/gpu_campaign.sh start SECONDS   # from the repo root: every job in the background (setsid), each
#                                         # stopped after SECONDS; then the collector packs the results
#   tools/gpu_campaign.sh status          # progress lines of every job
#   tools/gpu_campaign.sh collect DIR     # pack now (logs, JSON, compacted HDF5, USD) into DIR
#
# Jobs: the three 12 s stomach runs of issue 4 (liquid only at dx 1.2 mm; the EP and EB baselines at
# dx 1.5 mm) and the peristalsis occlusion sweep of issue 5 at a / dx = 8, 10 and 13. Runs write under $RUNS
# (default /root/runs); a stomach run stopped by the deadline keeps its outputs up to the last output interval
# (warpgut run flushes as it goes), and the packed HDF5 keeps its checkpoint, so it can go on elsewhere.
set -uo pipefail
RUNS=${RUNS:-/root/runs}
DEV=${DEV:-cuda:0}
repo=$(pwd)

job() {  # job NAME SECONDS CMD...: one background job in its own session, logged to $RUNS/NAME.log
  local name=$1 secs=$2
  shift 2
  (cd "$RUNS" && PYTHONUNBUFFERED=1 setsid nohup timeout "$secs" "$@" >"$RUNS/$name.log" 2>&1 &)
}

collect() {
  local dest=$1
  mkdir -p "$dest" "$RUNS/pack"
  for d in liquid ep eb; do
    for h in "$RUNS/$d"/*.h5; do
      [ -e "$h" ] && python3 "$repo/tools/compact_run.py" --keep-checkpoint "$h" "$RUNS/pack/$d.h5" >>"$RUNS/collect.log" 2>&1
    done
    for u in "$RUNS/$d"/*.usd; do
      [ -e "$u" ] && cp "$u" "$dest/$d.usd"
    done
  done
  cp "$RUNS"/*.log "$RUNS"/*.json "$RUNS/pack/" 2>/dev/null
  nvidia-smi --query-gpu=name,memory.used --format=csv >"$RUNS/pack/gpu.txt" 2>&1
  tar -C "$RUNS/pack" -czf "$dest/results.tar.gz" .
  ls -l "$dest"
  touch "$dest/done"
}

case "${1:-}" in
start)
  secs=${2:?seconds}
  mkdir -p "$RUNS"
  cp -r "$repo/scenes" "$RUNS/"
  stomach="python3 -m warpgut run --device $DEV --end-time 12 --snapshot-every 4 --fluid-stride 16 --json"
  job liquid "$secs" $stomach scenes/liquid_only.usda --out liquid --dx 0.0012
  job ep "$secs" $stomach scenes/ep_ys100.usda --out ep --dx 0.0015
  job eb "$secs" $stomach scenes/eb_ts0025.usda --out eb --dx 0.0015
  for phi in 0.2 0.4 0.6; do
    job "peri_$phi" "$secs" python3 "$repo/tools/sweep.py" peristalsis --set device=$DEV --set periods=1.2 \
      --set occlusion=$phi --grid dx=0.000625,0.0005,0.00038461538461538462 --out "$RUNS/peri_$phi.json"
  done
  job peri_long "$secs" python3 "$repo/tools/sweep.py" peristalsis --set device=$DEV --set periods=1.2 \
    --set occlusion=0.4 --set wavelength=0.1 --set wave_speed=0.02 --set viscosity=0.2 \
    --grid dx=0.0008333333333333334,0.000625 --out "$RUNS/peri_long.json"
  # the collector (unless NO_COLLECTOR=1: the caller packs): after the deadline, pack everything into /root/collect
  [ "${NO_COLLECTOR:-0}" = 1 ] || (PYTHONUNBUFFERED=1 setsid nohup bash -c "sleep $((secs + 20)); cd '$repo' && RUNS='$RUNS' tools/gpu_campaign.sh collect /root/collect" \
    >"$RUNS/collector.log" 2>&1 &)
  echo "started; deadline in $secs s"
  ;;
status)
  for f in "$RUNS"/*.log; do
    echo "== $(basename "$f"): $(tr '\r' '\n' <"$f" | grep -v '^\s*$' | tail -1 | cut -c1-220)"
  done
  nvidia-smi --query-gpu=name,utilization.gpu,memory.used --format=csv,noheader
  ;;
collect)
  collect "${2:?dir}"
  ;;
*)
  echo "usage: $0 start SECONDS | status | collect DIR" >&2
  exit 2
  ;;
esac
