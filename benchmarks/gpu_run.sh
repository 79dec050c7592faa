#!/usr/bin/env bash
# The GPU measurements of docs/performance.md in one call, on a machine with a CUDA device where
# `import warp` works (and `import particledyn`: installed, or this checkout on PYTHONPATH; Newton
# for the peer table: pip install newton==1.8.0). Each part runs under its own time limit and all
# of them under DEADLINE seconds; each writes its log to OUT (default ./gpu-results).
#
#   bash benchmarks/gpu_run.sh                    # every part, most telling first
#   bash benchmarks/gpu_run.sh peer implicit      # some parts
#   DEADLINE=300 OUT=/tmp/out bash benchmarks/gpu_run.sh
#
# Parts: tests (the CUDA-marked tests: fast path against reference on the device, every kernel
# compiled), alltests (every test's CUDA case, ~7 minutes: not in the default set), peer (particledyn against Newton, symplectic Euler, 256-2048), bench (throughput of the explicit
# solvers), implicit (implicit Euler's CG at 1024 x 1024), run64 (the main job's steps per second),
# batch (the batch tests on the device and batches of worlds against one big cloth), batchcuda (every
# batched solver's world against its solo run on the device, implicit batches; not in the default set),
# batchtune (4096 x 32^2 and 16384 x 16^2 by the batched symplectic step's form (a thread a particle;
# one block a world, its state in shared memory), register cap and block size, against the 2048^2
# cloth in the same process; not in the default set), batchab (the shared form's default at 4096 x 32^2 and
# 16384 x 16^2 without its staged tables, STAGE_MAX_SCALARS = 0, then with them; not in the default set), batchpeer
# (the same beside Newton's replicated worlds; not in the default set), stiff (implicit Euler's
# iterations over the first 1 s of the motion from rest and step time with the multigrid, 128-1024;
# stiff2048: the same at 2048 over its first 1 s, 1,187 steps (~4 minutes; not in the default set);
# stiff2048sweeps: the same with three finest-level sweeps, every step's iterations traced (not in the default set);
# stiffjacobi: the same with block Jacobi, at most 120 steps a row; stiffprofile: one multigrid
# step's launches and GPU time by kernel and level at 512 and 1024, rigid modes (one thread, then a
# warp a coarse row) and translations; stiffmixed: the rigid modes' motion at 1024 with the refresh
# in float64 (the default), with a warp a coarse row, and with float32 products (the stall); neither
# in the default set), run1024 (the main job at
# 1024 x 1024), run2048 (the main job at 2048 x 2048, 1 s), stiffframe (implicit Euler at one step a
# frame, 1/60 s: every step's CG iterations over the first 1 s, 60 steps, mean / max, 256-2048, the
# multigrid's defaults), stiffframejacobi (the same with the finest level's block-Jacobi sweeps of
# before the Chebyshev smoother; not in the default set), stiffscale (iterations and
# time a step against size, 64-2048, block Jacobi and multigrid, omega_max dt 200 and 1/60 s, the
# hierarchy's set-up and memory), contact (each collider's cost, Newton's contact beside), contactab (the
# colliders' cost at 1024 x 1024 before and after a change, in one call: none, sphere-grid, box, mesh and the draped
# sphere with the library of an earlier tree, BEFORE=DIR, or of a commit, BEFORE_REV=REV (git archive), under this
# tree's benchmark script, then this tree's with the mesh capped at 80 registers and Newton beside; not in the
# default set),
# selfcontact, meshcontact (the mesh collider at 1024 x 1024, uncapped and capped at 80 and 64
# registers, Newton's beside), selfcontact1024 (self-contact at 1024 x 1024 after the free half fell
# 600 steps), stiffpeer (the hanging cloth's time to 2 s against Newton's VBD at 256 and 512: our
# scene against VBD on the same corners at the matched material, and Newton's cloth as timed,
# fix_left at tri_ke = 1e4, against ours nailed along the same edge at that stiffness; each with
# its RMS error against its own fine reference: ours Verlet at its stable step), stiffpeer1024 (the
# same at 1024; VBD's reference skipped there by --ref-max-s).
# accuracyscale (not in the default set): the work-precision study of the hanging cloth at 256 x 256 over
# 1 s and 1024 x 1024 over 0.5 s, every solver against a float64 reference whose own error is measured,
# beside its float32 twin (the same method and step in float32), under the default wall-time budgets
# of 100 s and 430 s (logs accuracy256, accuracy1024; files in OUT/accuracy-N; 1024 alone in a call: ~300 s). sensitivity (not in the
# default set): the hanging cloth at 256 x 256 over 1 s, RK4 float64 at dt, dt/2, dt/4, perturbed by
# 1e-12 m and in float32 (benchmarks/hanging_cloth_sensitivity.py; log sensitivity256). profile (not in the default
# set): Nsight Compute's sections for the kernels of benchmarks/kernel_profile.py's windows (4,096 x 32^2 batch,
# the 2048^2 cloth, self-contact at 1024^2; logs ncu-CASE). sweepsab (not in the default set): the main job at 1024 and
# Newton's stiffness at 512 with the finest level smoothed twice (the default) and three times, alternating.
# selfcontactfan (not in the default set): self-contact at 1024 x 1024 with the range passes folding FANS="16 8 4"
# elements a thread (kernels.RANGE_FAN), one process each.
# selfcontactab (not in the default set): self-contact at 1024 x 1024 with the library of an earlier tree (BEFORE=DIR
# or BEFORE_REV=REV) and of this one, alternating twice, under this tree's benchmark script.
set -uo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
OUT=${OUT:-$PWD/gpu-results}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 RERUN_ANALYTICS=0
python3 -c 'import warp, particledyn' 2>/dev/null || export PYTHONPATH="$repo${PYTHONPATH:+:$PYTHONPATH}"
python3 -c 'import warp, sys; warp.config.quiet = True; sys.exit(0 if warp.is_cuda_available() else 1)' || {
  echo "gpu_run.sh: no CUDA device here (Warp finds none)"; exit 1; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null | tee "$OUT/gpu.txt"
python3 -c 'import warp; print("warp", warp.config.version)' | tee -a "$OUT/gpu.txt"
left() { echo $(( ${DEADLINE:-580} - SECONDS )); }
part() {  # part NAME LIMIT COMMAND...: COMMAND under min(LIMIT, the time left), its log in OUT/NAME.log
  local name=$1 limit=$2 t; shift 2
  t=$(( $(left) < limit ? $(left) : limit ))
  if (( t < 15 )); then echo "== $name: skipped (no time left)"; return; fi
  echo "== $name (limit ${t} s, at ${SECONDS} s)"
  (cd "$repo" && timeout "$t" "$@") > "$OUT/$name.log" 2>&1
  echo "   exit $? ; $OUT/$name.log"
  grep -E '^\|' "$OUT/$name.log" | tail -12
  tail -3 "$OUT/$name.log" | grep -v '^|'
}
before_tree() {  # the earlier tree for contactab: BEFORE, or the commit BEFORE_REV laid out by git archive
  if [[ -n ${BEFORE:-} ]]; then (cd "$repo" && cd "$BEFORE" && pwd); return; fi
  [[ -n ${BEFORE_REV:-} ]] || return 0
  local dir=${TMPDIR:-/tmp}/particledyn-before
  rm -rf "$dir" && mkdir -p "$dir" && git -C "$repo" archive "$BEFORE_REV" | tar -x -C "$dir" && echo "$dir"
}
run_part() {
  case $1 in
    peer) part peer 150 python3 benchmarks/newton_peer.py --device cuda:0 --sizes 256,1024,2048 --repeats 5 ;;
    tests) part tests 300 python3 -m pytest -q -p no:cacheprovider -m cuda tests ;;
    alltests) part alltests 500 python3 -m pytest -q -p no:cacheprovider -k cuda tests ;;
    bench) part bench 120 python3 -m particledyn bench throughput --device cuda:0 --sizes 256,1024 \
             --solvers symplectic-euler,verlet,rk4 --steps 64 --repeats 5 ;;
    implicit) part implicit 120 python3 benchmarks/implicit_scale.py --device cuda:0 --sizes 1024 --repeats 3 ;;
    run64) part run64 60 python3 -m particledyn run hanging-cloth --size 64 --device cuda:0 --steps 200000 \
             --solver symplectic-euler ;;
    batch) part batch-tests 240 python3 -m pytest -q -p no:cacheprovider tests/test_batch.py tests/test_sweep.py
           part batch 240 python3 benchmarks/batch_scale.py --device cuda:0 ;;
    batchcuda) part batch-cuda 240 python3 -m pytest -q -p no:cacheprovider tests/test_batch_cuda.py \
                 tests/test_batch_implicit.py ;;
    batchtune) part batch-tune 200 python3 benchmarks/batch_scale.py --device cuda:0 --configs 4096x32,16384x16 \
                 --variants particle/64/256,shared/0/256,shared/0/128,shared/0/64 ;;
    batchab) part batch-nostage 120 python3 -c "import sys; sys.path.insert(0, 'benchmarks'); import particledyn.batch as b
b.STAGE_MAX_SCALARS = 0
import batch_scale; batch_scale.main(['--device', 'cuda:0', '--configs', '4096x32,16384x16'])"
             part batch-stage 120 python3 benchmarks/batch_scale.py --device cuda:0 --configs 4096x32,16384x16 ;;
    batchpeer) part batch-newton 300 python3 benchmarks/batch_scale.py --device cuda:0 --newton \
                 --configs 64x32,512x32,4096x32 --repeats 3 ;;
    stiff) part stiff 240 python3 benchmarks/stiff_scale.py --device cuda:0 --motion --sizes 128 256 512 1024 \
             --omega-dt 200 --preconditioners multigrid --max-steps 600 ;;
    stiff2048) part stiff2048 330 python3 benchmarks/stiff_scale.py --device cuda:0 --motion --sizes 2048 \
             --omega-dt 200 --preconditioners multigrid --max-steps 1200 ;;
    stiff2048sweeps) part stiff2048sweeps 420 python3 benchmarks/stiff_scale.py --device cuda:0 --motion --trace \
             --sizes 2048 --omega-dt 200 --preconditioners multigrid --max-steps 1200 --mg sweeps=3 max_sweeps=3 ;;
    stiffjacobi) part stiffjacobi 150 python3 benchmarks/stiff_scale.py --device cuda:0 --motion --sizes 128 256 512 1024 \
             --omega-dt 200 --preconditioners jacobi --max-steps 120 ;;
    stiffprofile) part stiffprofile 300 bash -c 'for mg in "row_threads=1" "row_threads=32"; do python3 benchmarks/stiff_scale.py \
             --device cuda:0 --profile --sizes 512 1024 --near-null rigid --mg $mg; done; python3 benchmarks/stiff_scale.py \
             --device cuda:0 --profile --sizes 1024 --near-null translations --mg coarse_precision=same' ;;
    stiffmixed) part stiffmixed 420 bash -c 'for mg in "coarse_precision=products" "coarse_precision=products row_threads=32" \
             "coarse_precision=same"; do python3 benchmarks/stiff_scale.py --device cuda:0 --motion --sizes 1024 \
             --omega-dt 200 --preconditioners multigrid --max-steps 120 --near-null rigid --mg $mg; done' ;;
    run1024) part run1024 240 python3 -m particledyn run hanging-cloth --size 1024 --device cuda:0 ;;
    contact) part contact 150 python3 benchmarks/contact_cost.py --device cuda:0 --sizes 256,1024 --newton ;;
    contactab) cols=none,sphere-grid,box,mesh,sphere before=$(before_tree)
           if [[ -n $before ]]; then part contact-before 85 env PYTHONPATH="$before${PYTHONPATH:+:$PYTHONPATH}" python3 benchmarks/contact_cost.py \
               --device cuda:0 --sizes 1024 --colliders $cols --no-cloth-bare
           else echo "== contact-before: skipped (no earlier tree: BEFORE=DIR or BEFORE_REV=REV)"; fi
           part contact-after 115 python3 benchmarks/contact_cost.py --device cuda:0 --sizes 1024 --newton \
               --colliders none,sphere-grid,box,mesh,mesh-80r,sphere ;;
    selfcontact) part selfcontact 120 python3 benchmarks/self_contact_cost.py --device cuda:0 --sizes 256,1024 ;;
    meshcontact) part meshcontact 150 python3 benchmarks/contact_cost.py --device cuda:0 --sizes 1024 --newton \
             --colliders none,mesh,mesh-80r,mesh-64r ;;
    selfcontact1024) part selfcontact1024 120 python3 benchmarks/self_contact_cost.py --device cuda:0 --sizes 1024 \
             --settle 600 ;;
    stiffpeer) part stiffpeer 300 python3 benchmarks/stiff_peer.py --device cuda:0 --sizes 256,512 \
             --cases corners:matched,edge:newton --no-semi-implicit ;;
    stiffpeer1024) part stiffpeer1024 360 python3 benchmarks/stiff_peer.py --device cuda:0 --sizes 1024 \
             --cases corners:matched,edge:newton --no-semi-implicit --check-sizes 0 ;;
    stiffframe) part stiffframe 240 python3 benchmarks/stiff_scale.py --device cuda:0 --motion --trace \
             --sizes 256 512 1024 2048 --omega-dt --preconditioners multigrid --seconds 1 --max-steps 60 ;;
    stiffframejacobi) part stiffframejacobi 240 python3 benchmarks/stiff_scale.py --device cuda:0 --motion --trace \
             --sizes 256 512 1024 2048 --omega-dt --preconditioners multigrid --seconds 1 --max-steps 60 \
             --mg smoother=jacobi ;;
    stiffscale) part stiffscale 420 python3 benchmarks/stiff_scale.py --device cuda:0 --sizes 64 128 256 512 1024 2048 \
             --omega-dt 200 --steps 5 --max-iter 1500 ;;
    run2048) part run2048 300 python3 -m particledyn run hanging-cloth --size 2048 --device cuda:0 --duration 1 ;;
    accuracyscale) for n in ${ACCURACY_SIZES:-256 1024}; do  # (ACCURACY_SIZES: one of them)
             if (( n == 256 )); then span=1; limit=140; else span=0.5; limit=480; fi
             part "accuracy$n" $limit python3 -m particledyn bench accuracy --device cuda:0 --duration $span \
             --problems "hanging-cloth-$n" --out "$OUT/accuracy-$n" --force; done ;;
    profile) ncu=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
             if [[ -z $ncu ]]; then echo "== profile: skipped (no ncu)"; return; fi
             for c in ${PROFILE_CASES:-batch32 cloth2048 selfcontact1024}; do  # (PROFILE_CASES: some of them)
               part "ncu-$c" 200 "$ncu" --profile-from-start off --clock-control none --section SpeedOfLight \
                 --section LaunchStats --section Occupancy --section SchedulerStats --section WarpStateStats \
                 --section MemoryWorkloadAnalysis --section MemoryWorkloadAnalysis_Tables --section SourceCounters \
                 --print-details all python3 benchmarks/kernel_profile.py --case "$c"; done ;;
    selfcontactab) before=$(before_tree)
           if [[ -z $before ]]; then echo "== selfcontactab: skipped (no earlier tree: BEFORE=DIR or BEFORE_REV=REV)"; return; fi
           for k in 1 2; do
             part "selfcontact-before$k" 70 env PYTHONPATH="$before${PYTHONPATH:+:$PYTHONPATH}" python3 benchmarks/self_contact_cost.py --device cuda:0 \
               --sizes 1024 --settle 600
             part "selfcontact-after$k" 70 python3 benchmarks/self_contact_cost.py --device cuda:0 --sizes 1024 --settle 600
           done ;;
    selfcontactfan) for f in ${FANS:-16 8 4}; do  # the range passes' elements a thread (RANGE_FAN), one process each
             part "selfcontact-fan$f" 70 python3 -c "import sys; sys.path.insert(0, 'benchmarks')
import particledyn.kernels.forces.contact as k
k.RANGE_FAN = $f
import self_contact_cost; sys.exit(self_contact_cost.main(['--device', 'cuda:0', '--sizes', '1024', '--settle', '600']))"
           done ;;
    sweepsab) for sw in ${SWEEPS:-2 3 2 3}; do  # the finest level's sweeps (the coarser levels keep 2), alternating, one process each
               part "run1024-sweeps$sw" 90 python3 -c "import sys; import particledyn.solvers.multigrid as m
m.OPTIONS['sweeps'] = $sw
from particledyn.cli import main; sys.exit(main(['run', 'hanging-cloth', '--size', '1024', '--device', 'cuda:0']))"; done
             for sw in ${SWEEPS:-2 3 2 3}; do part "peer512-sweeps$sw" 60 python3 -c "import sys; sys.path.insert(0, 'benchmarks')
import particledyn.solvers.multigrid as m
m.OPTIONS['sweeps'] = $sw
import stiff_peer; sys.exit(stiff_peer.main(['--device', 'cuda:0', '--sizes', '512', '--cases', 'edge:newton',
    '--no-semi-implicit', '--no-newton', '--check-sizes', '0', '--ref-max-s', '0']))"; done ;;
    sensitivity) part sensitivity256 120 python3 benchmarks/hanging_cloth_sensitivity.py --device cuda:0 --size 256 \
             --duration 1 ;;
    *) echo "== $1: no such part (peer, tests, alltests, bench, implicit, run64, batch, batchcuda, batchtune, batchab, batchpeer, stiff, stiff2048, stiff2048sweeps, stiffjacobi, stiffprofile, stiffmixed, stiffframe, stiffframejacobi, stiffscale, run1024, run2048, contact, contactab, selfcontact, meshcontact, selfcontact1024, stiffpeer, stiffpeer1024, accuracyscale, sensitivity, profile, sweepsab, selfcontactab, selfcontactfan)" ;;
  esac
}
parts=("$@")
(( ${#parts[@]} )) || parts=(peer tests implicit bench run64)
for what in "${parts[@]}"; do run_part "$what"; done
echo "== done in ${SECONDS} s; logs in $OUT"
