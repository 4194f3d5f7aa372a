#!/usr/bin/env bash
# On the CUDA machine, from the repo root (runs/device carried along).
#   bash tools/device/run.sh FIRST LAST WAIT_S   start jobs FIRST..LAST of runs/device/jobs.json side by side (setsid:
#                                                they outlive the call), wait up to WAIT_S seconds for all, collect
#   bash tools/device/run.sh fetch               collect again (a later call while the machine is warm)
# Both put into $OUT (or ./device_out), by priority, what fits one call's return (8 files, 60 MB here) of
# `jobs.py collect`'s files, and name the files left for the next `fetch`. Here: python tools/device/jobs.py receive.
set -u
out=${OUT:-device_out}
export PYTHONPATH=$PWD
mkdir -p /tmp/device_runs/logs "$out"
if [ "$1" != fetch ]; then
  for i in $(seq "$1" "$2"); do
    setsid nohup python3 tools/device/jobs.py train "$i" > /tmp/device_runs/logs/$i.log 2>&1 < /dev/null &
  done
  count=$(( $2 - $1 + 1 ))
  for _ in $(seq 1 "$3"); do
    [ "$(ls /tmp/device_runs/*/done.json 2>/dev/null | wc -l)" -ge "$count" ] && break
    sleep 1
  done
fi
nvidia-smi --query-gpu=name,memory.used,utilization.gpu --format=csv
for d in /tmp/device_runs/*/; do
  b=$(basename "$d"); [ "$b" = logs ] || echo "$b: $(tail -1 "$d"/log.csv 2>/dev/null)"
done
tail -n 3 /tmp/device_runs/logs/*.log
rm -rf /tmp/collected && python3 tools/device/jobs.py collect /tmp/device_runs /tmp/collected || exit 1
sent=0; files=0
touch /tmp/device_runs/sent
for p in /tmp/collected/small.tar /tmp/collected/keygrid.pt.* /tmp/collected/pointnet2.pt.* \
         /tmp/collected/skeleton_merger.pt.*; do
  [ -f "$p" ] || continue
  f=$(basename "$p")
  size=$(stat -c %s "$p")
  if [ "$1" = fetch ] && grep -qxF "$f $size" /tmp/device_runs/sent; then continue; fi
  if [ $files -lt 8 ] && [ $(( sent + size )) -le 60000000 ]; then
    cp "$p" "$out/"; sent=$(( sent + size )); files=$(( files + 1 )); echo "$f $size" >> /tmp/device_runs/sent
  else
    echo "left for the next fetch: $f ($size bytes)"
  fi
done
echo "returned $files files, $sent bytes"
