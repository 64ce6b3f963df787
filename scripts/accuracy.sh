#!/usr/bin/env bash
# Every estimator's error and CPU-seconds on one scene, against a path-traced reference of every
# bounce (docs/BENCHMARKS.md, "Accuracy").
#
#   scripts/accuracy.sh NAME SCENE|- REFERENCE_PATHS [BAKE FLAGS...]
#   scripts/accuracy.sh point scenes/cornell_point/CornellPoint.glb 2048 --resolution 256
#
# Error: relative RMSE of the combined light over every page's covered texels (`lightbake diff`),
# the reference's own noise included. CPU-s: user + system time of the whole bake.
set -euo pipefail
bin=${LIGHTBAKE:-target/release/lightbake}
name=$1; scene=$2; paths=$3; shift 3
args=(); [ "$scene" != "-" ] && args=("$scene")
out=${OUT:-target/accuracy}/$name
mkdir -p "$out"
if [ ! -d "$out/ref" ]; then
  "$bin" -q bake "${args[@]}" "$@" --backend cpu --method reference --samples "$paths" \
    --denoise off --stitch off -o "$out/ref" >/dev/null
fi
run() {
  label=$1; shift
  /usr/bin/time -f "%U %S" -o "$out/time.txt" "$bin" -q bake "${args[@]}" --backend cpu "$@" -o "$out/$label" >/dev/null
  cpu=$(awk '{printf "%.1f", $1 + $2}' "$out/time.txt")
  # diff exits 1 on any drift, which every estimator shows against the reference.
  err=$({ "$bin" diff "$out/ref" "$out/$label" --json || [ $? -eq 1 ]; } | python3 -c '
import json, sys
num = den = 0.0
for p in json.load(sys.stdin)["pages"]:
    g, n = p["groups"]["combined"], p["covered"]
    num += g["rmse"] ** 2 * n
    den += (g["rmse"] / max(g["rel_rmse"], 1e-12)) ** 2 * n
print("%.1f%%" % (100 * (num / den) ** 0.5))')
  echo "$name | $label | $err | $cpu"
}
run medium "$@"
run draft "$@" --quality draft
run high "$@" --quality high
run auto "$@" --quality auto
run rsm "$@" --method rsm
run rsm-full "$@" --method rsm-full
run vpl "$@" --method vpl
run rsm-rays "$@" --method rsm-rays
run reference-256 "$@" --method reference --samples 256
