#!/usr/bin/env bash
# One GPU session on the lent CUDA machine (see ../shared/gpu/pack.sh): install Warp and the project,
# run the test suite on CUDA, then the benchmarks. Writes logs under $OUT.
#   usage (step 3 of pack.sh): bash benchmarks/gpu_session.sh [tests|bench|all]
set -uo pipefail
what=${1:-all}
repo=$(pwd)
bash .gpuc/install.sh || exit 1
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl 2>/dev/null
export PYTHONPATH=/tmp/site/project:/tmp/site PYTHONUNBUFFERED=1 RERUN_ANALYTICS=0
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm --format=csv | tee "$OUT/gpu.txt"
cd /tmp
if [[ $what == tests || $what == all ]]; then
  PD_TEST_DEVICES=cuda:0 timeout ${TEST_TIMEOUT:-400} python3 -m pytest "$repo/tests" -q -p no:cacheprovider -k cuda \
    --ignore="$repo/tests/test_recorder.py" --ignore="$repo/tests/test_cli.py" --ignore="$repo/tests/test_examples.py" \
    2>&1 | tee "$OUT/tests_cuda.log" | tail -25
fi
if [[ $what == bench || $what == all ]]; then
  timeout 120 python3 -m particledyn.bench throughput --device cuda:0 --sizes 64,256,1024 --solvers symplectic-euler,verlet,rk4 --steps 50 --repeats 5 --out "$OUT" 2>&1 | tee "$OUT/throughput.log" | tail -12
  timeout 120 python3 "$repo/benchmarks/newton_peer.py" --device cuda:0 --sizes 64,256,1024 2>&1 | tee "$OUT/newton_peer.log" | tail -6
fi
