#!/usr/bin/env bash
# One GPU session on the lent CUDA machine (see ../shared/gpu/pack.sh): install Warp, Newton and the
# project, then the parts asked for, each under its own time limit. Writes logs under $OUT.
#   usage (step 3 of pack.sh): bash benchmarks/gpu_session.sh [check] [layouts] [bench] [peer] [implicit] [tests]
set -uo pipefail
repo=$(pwd)
bash .gpuc/install.sh >/dev/null || exit 1
export PYTHONPATH=/tmp/site/project:/tmp/site PYTHONUNBUFFERED=1 RERUN_ANALYTICS=0
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
cd /tmp
q() { grep -v -E "^Module |^Warp |^   " ; }
for what in "$@"; do
  echo "== $what"
  case $what in
    check) timeout 120 python3 "$repo/benchmarks/gpu_check.py" --device cuda:0 2>&1 | tee "$OUT/check.log" | q ;;
    layouts) timeout 90 python3 "$repo/benchmarks/layouts.py" --sizes 256,1024,2048 2>&1 | tee "$OUT/layouts.log" | q ;;
    bench) timeout 150 python3 -m particledyn bench throughput --device cuda:0 --sizes 64,256,1024 \
             --solvers symplectic-euler,verlet,rk4 --steps 64 --repeats 5 --out "$OUT/throughput" 2>&1 \
             | tee "$OUT/throughput.log" | q | tail -40 ;;
    peer) timeout 240 python3 "$repo/benchmarks/newton_peer.py" --device cuda:0 --sizes 64,256,1024,2048 2>&1 \
             | tee "$OUT/newton_peer.log" | q | tail -8 ;;
    implicit) timeout 120 python3 "$repo/benchmarks/implicit_scale.py" --device cuda:0 --sizes 256,1024 2>&1 \
             | tee "$OUT/implicit_scale.log" | q | tail -12 ;;
    tests) PD_TEST_DEVICES=cuda:0 timeout ${TEST_TIMEOUT:-420} python3 -m pytest "$repo/tests" -q -p no:cacheprovider -k cuda \
             --ignore="$repo/tests/test_cli.py" --ignore="$repo/tests/test_examples.py" \
             --ignore="$repo/tests/test_signals.py" 2>&1 | tee "$OUT/tests_cuda.log" | tail -25 ;;
  esac
done
