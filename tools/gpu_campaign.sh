#!/usr/bin/env bash
# The GPU runs of one lease of the device, started together on one GPU machine that holds them for a fixed time.
#
#   [JOBS='liquid peri*'] tools/gpu_campaign.sh start SECONDS   # from the repo root: the jobs in the background (setsid), each
#                                         # stopped after SECONDS; then the collector packs the results
#                                         # (RUN_ARGS: more flags for every stomach run, e.g. --density-tolerance 0.2;
#                                         # THEN='ep': those jobs once the first have ended, e.g. JOBS=eb THEN=ep;
#                                         # the collector packs at the first deadline, so pack with collect)
#   tools/gpu_campaign.sh status          # progress lines of every job
#   tools/gpu_campaign.sh wait SECONDS    # until no job is left or SECONDS have passed, then status
#   [KEEP=] tools/gpu_campaign.sh collect DIR  # pack now (logs, JSON, compacted HDF5, USD) into DIR; KEEP= (empty)
#                                         # drops the checkpoints (finished runs)
#
# Jobs: the 12 s stomach runs of issue 4 (liquid only at dx 1.2 mm, with the default kernel (the cubic with the
# Thomas-Couchman gradient), the plain cubic and the Wendland C2;
# the EP and EB baselines at dx 1.5 mm), the peristalsis occlusion sweep of issue 5 at a / dx = 10 and 13, and
# issue 3's plates at H / dx 12-16. Runs write under $RUNS
# (default /root/runs); a stomach run stopped by the deadline keeps its outputs up to the last output interval
# (warpgut run flushes as it goes), and the packed HDF5 keeps its checkpoint, so it can go on elsewhere: a stomach
# job whose folder $RUNS/NAME already holds SCENE.h5 and SCENE.usd resumes from that checkpoint (--resume).
set -uo pipefail
RUNS=${RUNS:-/root/runs}
DEV=${DEV:-cuda:0}
repo=$(pwd)
busy='[w]arpgut run|[s]weep.py'  # pgrep -f pattern of a running job (the brackets keep it from matching itself)

job() {  # job NAME SECONDS CMD...: one background job in its own session, logged to $RUNS/NAME.log; only the
         # jobs whose name matches a word of $JOBS, a glob (default: all; 'liquid' is the default-kernel run
         # alone, 'liquid*' all three)
  local name=$1 secs=$2 w
  shift 2
  for w in ${JOBS:-'liquid*' ep eb 'peri*' 'plate*'}; do [[ $name == $w ]] && break; w=""; done
  [ -n "$w" ] || return 0
  (cd "$RUNS" && PYTHONUNBUFFERED=1 setsid nohup timeout "$secs" "$@" >"$RUNS/$name.log" 2>&1 &)
}

resume() {  # --resume where the stomach run's folder under $RUNS already holds its HDF5 file (a run packed by an
            # earlier lease: cat its parts back into $RUNS/NAME/ under the scene's name, and its gunzipped USD if it
            # came back too; without it the resumed run writes a new USD from its checkpoint)
  local h
  for h in "$RUNS/$1"/*.h5; do
    [ -e "$h" ] && echo --resume && return
  done
}

collect() {  # into DEST, within what a device call brings back (8 files of at most 16 MiB): one compacted HDF5
             # per stomach run (split into 15 MiB parts where bigger: cat them back), results.tar.gz (logs, JSON),
             # then the gzipped USD files while room is left
  local dest=$1 f
  mkdir -p "$dest" "$RUNS/pack" "$RUNS/usd"
  for d in liquid liquid_w liquid_c ep eb ep2 eb2; do
    for h in "$RUNS/$d"/*.h5; do
      [ -e "$h" ] && python3 "$repo/tools/compact_run.py" ${KEEP---keep-checkpoint} "$h" "$dest/$d.h5" >>"$RUNS/collect.log" 2>&1
    done
    for u in "$RUNS/$d"/*.usd; do
      [ -e "$u" ] && gzip -c "$u" >"$RUNS/usd/$d.usd.gz"
    done
  done
  cp "$RUNS"/*.log "$RUNS"/*.json "$RUNS/pack/" 2>/dev/null
  nvidia-smi --query-gpu=name,memory.used --format=csv >"$RUNS/pack/gpu.txt" 2>&1
  tar -C "$RUNS/pack" -czf "$dest/results.tar.gz" .
  for f in "$dest"/*; do
    if [ "$(stat -c%s "$f")" -gt 15728640 ]; then split -b 15M -d "$f" "$f.part" && rm "$f"; fi
  done
  for f in "$RUNS"/usd/*.usd.gz; do
    [ -e "$f" ] && [ "$(ls "$dest" | wc -l)" -lt 8 ] && [ "$(stat -c%s "$f")" -le 15728640 ] && cp "$f" "$dest/"
  done
  ls -l "$dest"
  touch "$dest.done"
}

status() {  # the last progress line of every job's log, and the card's load
  local f
  for f in "$RUNS"/*.log; do
    echo "== $(basename "$f"): $(tr '\r' '\n' <"$f" | grep -v '^\s*$' | tail -1 | cut -c1-220)"
  done
  nvidia-smi --query-gpu=name,utilization.gpu,memory.used --format=csv,noheader
}

case "${1:-}" in
start)
  secs=${2:?seconds}
  mkdir -p "$RUNS"
  cp -r "$repo/scenes" "$RUNS/"
  stomach="python3 -m warpgut run --device $DEV --end-time 12 --snapshot-every 4 --fluid-stride 16 --json ${RUN_ARGS:-}"
  stomach_job() {  # stomach_job NAME SCENE ARGS...: warpgut run of scenes/SCENE.usda into $RUNS/NAME (resumed there)
    local name=$1 scene=$2
    shift 2
    job "$name" "$secs" $stomach "scenes/$scene.usda" --out "$name" "$@" $(resume "$name")
  }
  stomach_job liquid liquid_only --dx 0.0012
  stomach_job liquid_w liquid_only --dx 0.0012 --kernel wendland_c2
  stomach_job liquid_c liquid_only --dx 0.0012 --kernel cubic
  # the EP and EB baselines at dx 1.5 mm, the TAC's neck held at 3 dx (4.5 mm; the table's closes to 2.8 mm at
  # 10.9 s, and at one spacing the liquid between it and the closed sphincter was shut in and compressed by 28-70 %,
  # docs/results.md, 2026-12-15, commit decf0f2; opened at a checkpoint instead, the shut-in liquid's release blew
  # up, commit 5f09473); the EB beads' density bound at 0.5 (bead 1's particles against the TAC's wall reached
  # 1.26-1.51 rho0 over 9.49-9.63 s while the wet wall entered their continuity; without it 1.15 at 9.5 s, CPU,
  # commit 5f09473). Both from t = 0 (2026-12-16, commit 5dfb47a, with the fix of commit afaba2e: both reached
  # 12 s, EP alone 217 steps/s, EB alone 213 on an H200)
  stomach_job ep ep_ys100 --dx 0.0015 --neck-gap 0.0045
  stomach_job eb eb_ts0025 --dx 0.0015 --neck-gap 0.0045 --solid-density-tolerance 0.5
  # the EP and EB baselines at dx 2 mm, begun on the CPU (2026-12-15, commits dfc8efb-710c284): resumed from their
  # checkpoints under $RUNS
  stomach_job ep2 ep_ys100 --dx 0.002
  stomach_job eb2 eb_ts0025 --dx 0.002
  # peristalsis (issue 5): the finer points of the convergence, all three occlusions at a / dx = 13, phi 0.2 also at 10
  peri="python3 $repo/tools/sweep.py peristalsis --set device=$DEV --set periods=1.2"
  job peri_0.2 "$secs" $peri --set occlusion=0.2 --grid dx=0.00038461538461538462,0.0005 --out "$RUNS/peri_0.2.json"
  for phi in 0.4 0.6; do
    job "peri_$phi" "$secs" $peri --set occlusion=$phi --grid dx=0.00038461538461538462 --out "$RUNS/peri_$phi.json"
  done
  # plate (issue 3), with the density's compensated sum: the plates of commit a6f3e06 that came out 15-20 % slow
  # (L = 0.3 m at H / dx 16, H = 10 mm at H / dx 12), H = 10 mm at 16, and L = 0.2 m at H / dx 12
  # and 16, L = 0.15 m at 16 over the default 1.5 periods
  plate="python3 $repo/tools/sweep.py plate --set device=$DEV"
  job plate_L03 "$secs" $plate --set dx=0.00125 --set length=0.3 --out "$RUNS/plate_L03.json"
  job plate_L02_12 "$secs" $plate --set dx=0.0016666666666666667 --out "$RUNS/plate_L02_12.json"
  job plate_L02_16 "$secs" $plate --set dx=0.00125 --out "$RUNS/plate_L02_16.json"
  job plate_L015 "$secs" $plate --set length=0.15 --set dx=0.00125 --out "$RUNS/plate_L015.json"
  job plate_H12 "$secs" $plate --set thickness=0.01 --set dx=0.00083333333333333333 --out "$RUNS/plate_H12.json"
  job plate_H16 "$secs" $plate --set thickness=0.01 --set dx=0.000625 --out "$RUNS/plate_H16.json"
  if [ -n "${THEN:-}" ]; then  # the next jobs when these have ended (their own deadline: SECONDS again)
    (setsid nohup bash -c ": then-waiter; sleep 30
      while pgrep -f '$busy' >/dev/null; do sleep 3; done; cd '$repo' &&
      JOBS='$THEN' THEN= RUN_ARGS='${RUN_ARGS:-}' RUNS='$RUNS' NO_COLLECTOR=1 tools/gpu_campaign.sh start $secs" \
      >"$RUNS/then.log" 2>&1 &)
  fi
  # the collector (unless NO_COLLECTOR=1: the caller packs): after the deadline, pack everything into /root/collect
  [ "${NO_COLLECTOR:-0}" = 1 ] || (PYTHONUNBUFFERED=1 setsid nohup bash -c "sleep $((secs + 20)); cd '$repo' && RUNS='$RUNS' tools/gpu_campaign.sh collect /root/collect" \
    >"$RUNS/collector.log" 2>&1 &)
  echo "started; deadline in $secs s"
  ;;
status)
  status
  ;;
wait)
  end=$(( $(date +%s) + ${2:?seconds} ))
  sleep 5
  while [ "$(date +%s)" -lt "$end" ] && pgrep -f "$busy|[t]hen-waiter" >/dev/null; do
    sleep 10
  done
  status
  ;;
collect)
  collect "${2:?dir}"
  ;;
*)
  echo "usage: $0 start SECONDS | status | wait SECONDS | collect DIR" >&2
  exit 2
  ;;
esac
