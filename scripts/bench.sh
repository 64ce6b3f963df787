#!/usr/bin/env bash
# The speed rows of docs/BENCHMARKS.md: for each scene and flags, the whole bake's wall
# seconds, CPU-seconds and peak memory (the median of RUNS runs of GNU time), then each pass's
# best time over three bakes in memory (`lightbake bench`).
#
#   scripts/bench.sh            # every row, RUNS=5
#   RUNS=3 scripts/bench.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${LIGHTBAKE:-target/release/lightbake}
runs=${RUNS:-5}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

row() {
  local scene=$1; shift
  local args=(); [ "$scene" != "-" ] && args=("$scene")
  for _ in $(seq "${ROW_RUNS:-$runs}"); do
    /usr/bin/time -f "%e %U %S %M" -o "$out/t" "$bin" -q bake "${args[@]}" --backend cpu "$@" -o "$out/o" >/dev/null
    cat "$out/t" >> "$out/times"
  done
  # Medians of wall, user + system, and peak resident memory (KiB → MiB).
  local figures
  figures=$(python3 - "$out/times" <<'PY'
import statistics, sys
rows = [list(map(float, l.split())) for l in open(sys.argv[1])]
wall = statistics.median(r[0] for r in rows)
cpu = statistics.median(r[1] + r[2] for r in rows)
peak = statistics.median(r[3] for r in rows) / 1024
print(f"{wall:.2f} s wall, {cpu:.2f} CPU-s, {peak:.0f} MiB")
PY
)
  rm -f "$out/times"
  local passes
  passes=$("$bin" -q bench "${args[@]}" --backend cpu --repeat 3 "$@" |
    awk '/^pass/{p=1; next} p && NF==3 {printf "%s %.0f, ", $1, $2} /^(gather|bounces):/{print ""; print}' | sed 's/, $//')
  echo "${scene} $*: ${figures}"
  echo "  ${passes}"
}

row -
row scenes/depth_of_field_bevy/DepthOfFieldExample.glb
ROW_RUNS=$(( runs < 3 ? runs : 3 )) row scenes/mixed_lighting_chair_bevy/ChairGrid.gltf
row scenes/mixed_lighting_chair_bevy/MixedLightingExample.gltf
row scenes/cornell_point/CornellPoint.glb
for q in draft medium high auto; do row scenes/two_quads/TwoQuads.glb --quality "$q"; done
ROW_RUNS=$(( runs < 3 ? runs : 3 )) row scenes/mixed_lighting_chair_bevy/MixedLightingExample.gltf --uv keep
