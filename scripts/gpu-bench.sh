#!/usr/bin/env bash
# GPU benchmark: the point-lit room on a 1024² and a 2048² atlas with 400 gather samples,
# printing each pass's time, texels/s and gather samples/s. On a real GPU it runs in well under
# five minutes; `--cpu` adds the same bakes on the CPU for comparison (much slower).
#
#   scripts/gpu-bench.sh [--cpu] [SCENE]
set -euo pipefail
cd "$(dirname "$0")/.."
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"

backends=(gpu)
if [[ "${1:-}" == "--cpu" ]]; then
  backends+=(cpu)
  shift
fi
scene="${1:-scenes/cornell_point/CornellPoint.glb}"

cargo build --release --quiet
bin=target/release/lightbake
for resolution in 1024 2048; do
  for backend in "${backends[@]}"; do
    echo "== $scene, ${resolution}² atlas, 400 samples, --backend $backend"
    "$bin" bench "$scene" --resolution "$resolution" --samples 400 --backend "$backend" --repeat 3
    echo
  done
done
