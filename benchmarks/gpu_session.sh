#!/usr/bin/env bash
# One GPU session on the lent CUDA machine (see ../shared/gpu/pack.sh): install Warp, Newton and the
# project, then the parts asked for. Writes logs under $OUT.
#   usage (step 3 of pack.sh): bash benchmarks/gpu_session.sh [check] [layouts] [bench] [bench2048] [peer] [tests]
set -uo pipefail
repo=$(pwd)
bash .gpuc/install.sh >/dev/null || exit 1
export PYTHONPATH=/tmp/site/project:/tmp/site PYTHONUNBUFFERED=1 RERUN_ANALYTICS=0
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm --format=csv,noheader | tee "$OUT/gpu.txt"
cd /tmp
for what in "$@"; do
  case $what in
    check) timeout 150 python3 "$repo/benchmarks/gpu_check.py" --device cuda:0 2>&1 | tee "$OUT/check.log" | grep -v "^Module" ;;
    layouts) timeout 150 python3 "$repo/benchmarks/layouts.py" --sizes 256,1024,2048 2>&1 | tee "$OUT/layouts.log" | grep -v "^Module" ;;
    bench) timeout 240 python3 -m particledyn.bench throughput --device cuda:0 --sizes 64,256,1024 \
             --solvers symplectic-euler,verlet,rk4 --steps 64 --repeats 5 2>&1 | tee "$OUT/throughput.log" | grep -v "^Module" | tail -30 ;;
    bench2048) timeout 200 python3 -m particledyn.bench throughput --device cuda:0 --sizes 2048 \
             --solvers symplectic-euler,rk4 --steps 64 --repeats 3 2>&1 | tee "$OUT/throughput2048.log" | grep -v "^Module" | tail -8 ;;
    peer) timeout 300 python3 "$repo/benchmarks/newton_peer.py" --device cuda:0 --sizes 64,256,1024,2048 2>&1 \
             | tee "$OUT/newton_peer.log" | grep -v "^Module" | tail -8 ;;
    tests) PD_TEST_DEVICES=cuda:0 timeout ${TEST_TIMEOUT:-400} python3 -m pytest "$repo/tests" -q -x -p no:cacheprovider -k cuda \
             --ignore="$repo/tests/test_recorder.py" --ignore="$repo/tests/test_cli.py" --ignore="$repo/tests/test_examples.py" \
             2>&1 | tee "$OUT/tests_cuda.log" | tail -15 ;;
  esac
done
