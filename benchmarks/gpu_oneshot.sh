#!/usr/bin/env bash
# The whole GPU session in one call (device time is scarce): after `cp .gpua/* /tmp/stage/` in a
# first call, this one (carrying .gpub and .gpuc) installs and runs the parts named (default: the
# whole session, most valuable first), each under its own limit and all of it under $DEADLINE
# (580 s); logs and tables under $OUT.   usage: DEADLINE=570 bash benchmarks/gpu_oneshot.sh [PART ...]
set -uo pipefail
repo=$(pwd)
cp .gpub/* /tmp/stage/ && bash .gpuc/install.sh >/dev/null || exit 1
export PYTHONPATH=/tmp/site/project:/tmp/site PYTHONUNBUFFERED=1 RERUN_ANALYTICS=0
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
cd /tmp
q() { grep -v -E "^Module |^Warp |^   " ; }
left() { echo $(( ${DEADLINE:-580} - SECONDS )); }
part() {  # part NAME LIMIT COMMAND...: runs COMMAND under min(LIMIT, time left)
  local name=$1 limit=$2; shift 2
  local t=$(( $(left) < limit ? $(left) : limit ))
  if (( t < 15 )); then echo "== $name: skipped (no time left)"; return; fi
  echo "== $name (limit ${t}s, at ${SECONDS}s)"
  timeout "$t" "$@" 2>&1 | tee "$OUT/$name.log" | q | tail -${TAILN:-45}
}
# choose-walk: the springs' ELL prefetch with the fastest symplectic step in explore-steps' table, for
# every later part (a sitecustomize that sets particledyn.Springs.ell_prefetch; benchmarks only)
choose_walk() {
  local walk=states best= label t
  for label in "states:states ahead" "slots:slots ahead" "none:one slot at a time"; do
    t=$(grep -F "| symplectic-euler | ell, ${label#*:}, block 256 |" "$OUT/explore-steps.log" | awk -F'|' '{print $4+0}')
    [[ -n "$t" ]] || continue
    echo "   ${label#*:}: $t us"
    if [[ -z "$best" ]] || awk "BEGIN{exit !($t < $best)}"; then best=$t; walk=${label%%:*}; fi
  done
  mkdir -p /tmp/site_walk
  printf 'import particledyn\nparticledyn.Springs.ell_prefetch = "%s"\n' "$walk" > /tmp/site_walk/sitecustomize.py
  export PYTHONPATH=/tmp/site_walk:$PYTHONPATH
  echo "== choose-walk: $walk (${best:-no table} us per symplectic step)" | tee "$OUT/choose-walk.log"
}
# parts (the arguments, in order; default: all but explore)
run_part() {
  case $1 in
    peer) part peer 150 python3 "$repo/benchmarks/newton_peer.py" --device cuda:0 --sizes 256,1024,2048 --repeats 5 ;;
    check) part check 60 python3 "$repo/benchmarks/gpu_check.py" --device cuda:0 ;;
    bench) part bench 100 python3 -m particledyn bench throughput --device cuda:0 --sizes 256,1024 \
             --solvers symplectic-euler,verlet,rk4 --steps 64 --repeats 5 ;;
    run64) part run64 40 python3 -m particledyn run hanging-cloth --size 64 --device cuda:0 --steps 200000 \
             --solver symplectic-euler ;;
    implicit) part implicit 100 python3 "$repo/benchmarks/implicit_scale.py" --device cuda:0 --sizes 1024 --repeats 3 \
             --per-pass ${PER_PASS:-1,2} ;;
    explore) TAILN=80 part explore 200 python3 "$repo/benchmarks/gpu_explore.py" --device cuda:0 --size 1024 \
             --blocks 256,128 ;;
    explore-steps) TAILN=20 part explore-steps 180 python3 "$repo/benchmarks/gpu_explore.py" --device cuda:0 \
             --size 1024 --parts steps --blocks ${BLOCKS:-256} ;;
    explore-rk) TAILN=20 part explore-rk 100 python3 "$repo/benchmarks/gpu_explore.py" --device cuda:0 \
             --size 1024 --parts steps --blocks 256 --walks slots ;;
    newtests) PD_TEST_DEVICES=cuda:0 TAILN=30 part newtests ${TESTS_LIMIT:-150} python3 -m pytest -q -p no:cacheprovider \
             -k "cuda and (rk4 or midpoint or implicit or dop853)" "$repo/tests/test_rk_fused.py" "$repo/tests/test_implicit.py" \
             "$repo/tests/test_fastpath.py" ;;
    implicit-configs) part implicit-configs 170 python3 "$repo/benchmarks/implicit_scale.py" --device cuda:0 --sizes 1024 \
             --repeats 3 --configs ${CONFIGS:-2:-:-,4:-:-,4:5:-,4:5:5} ;;
    explore-launches) TAILN=90 part explore-launches 210 python3 "$repo/benchmarks/gpu_explore.py" --device cuda:0 \
             --size 1024 --parts launches --cg ${CG:-default} ;;
    peer1024) part peer1024 90 python3 "$repo/benchmarks/newton_peer.py" --device cuda:0 --sizes 1024 --repeats 5 ;;
    rktests) PD_TEST_DEVICES=cuda:0 TAILN=30 part rktests 200 python3 -m pytest -q -p no:cacheprovider -k cuda \
             "$repo/tests/test_rk_fused.py" "$repo/tests/test_dop853.py" "$repo/tests/test_rk45.py" ;;
    tests) PD_TEST_DEVICES=cuda:0 TAILN=30 part tests 400 python3 -m pytest -q -p no:cacheprovider -k cuda \
             "$repo/tests/test_fastpath.py" "$repo/tests/test_fastpath_watchdog.py" "$repo/tests/test_implicit.py" \
             "$repo/tests/test_deriv.py" "$repo/tests/test_collisions.py" "$repo/tests/test_solvers.py" ;;
    alltests) PD_TEST_DEVICES=cuda:0 TAILN=30 part alltests 400 python3 -m pytest -q -p no:cacheprovider -k cuda \
             "$repo/tests" --ignore="$repo/tests/test_cli.py" --ignore="$repo/tests/test_examples.py" \
             --ignore="$repo/tests/test_signals.py" ;;
    choose-walk) choose_walk ;;
    bench2048) part bench2048 80 python3 -m particledyn bench throughput --device cuda:0 --sizes 2048 \
             --solvers symplectic-euler,rk4 --steps 64 --repeats 3 ;;
    *) echo "== $1: no such part" ;;
  esac
}
parts=("$@")
(( ${#parts[@]} )) || parts=(peer check bench run64 implicit rktests tests bench2048)
for what in "${parts[@]}"; do run_part "$what"; done
echo "== done at ${SECONDS}s"
