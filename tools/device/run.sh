#!/usr/bin/env bash
# On the CUDA machine, from the repo root (runs/device carried along): start jobs FIRST..LAST of
# runs/device/jobs.json side by side, wait up to WAIT_S seconds for all, copy each run's extractor.pt, log.csv and
# done.json to $OUT (or ./device_out). Usage: bash tools/device/run.sh FIRST LAST WAIT_S
set -u
out=${OUT:-device_out}
python3 -c "import tqdm" 2>/dev/null || python3 -m pip install -q --no-index --target /tmp/site runs/device/wheels/*.whl
export PYTHONPATH=/tmp/site:$PWD
mkdir -p /tmp/device_runs/logs "$out"
for i in $(seq "$1" "$2"); do
  setsid nohup python3 tools/device/jobs.py train "$i" > /tmp/device_runs/logs/$i.log 2>&1 < /dev/null &
done
count=$(( $2 - $1 + 1 ))
for _ in $(seq 1 "$3"); do
  [ "$(ls /tmp/device_runs/*/done.json 2>/dev/null | wc -l)" -ge "$count" ] && break
  sleep 1
done
nvidia-smi --query-gpu=name,memory.used,utilization.gpu --format=csv
for d in /tmp/device_runs/*/; do
  b=$(basename "$d"); [ "$b" = logs ] && continue
  mkdir -p "$out/$b"; cp "$d"/extractor.pt "$d"/log.csv "$d"/done.json "$out/$b/" 2>/dev/null
  echo "$b: $(tail -1 "$d"/log.csv 2>/dev/null)"
done
cp -r /tmp/device_runs/logs "$out/"
