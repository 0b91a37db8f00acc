#!/usr/bin/env bash
# GPU benchmark run on the lent machine (see ../shared/GPU.md for bringing Warp there).
# Usage (in the checkout, after .gpu/setup.sh): bash benchmarks/gpu.sh run tests   (or: targets, ffd, skinning ...)
# Each benchmark's log goes to $OUT/<name>.txt (or /tmp if OUT is unset). "run" is benchmarks/run.py
# (everything in one process, about 6 minutes): its results-cuda0.json and throughput PNG go to $OUT
# too; bring the JSON back and render RESULTS.md here with
#   python benchmarks/run.py --from-json <fetched>/results-cuda0.json
# ("run-quick": the same with --quick, files named results-cuda0-quick.json). If one command cannot hold
# it all, split it: run.py --only ceiling,ffd,skinning in one call and --only shape_matching,export in the
# next, then pass both JSONs to --from-json (they are merged).
set -uo pipefail
export PYTHONPATH=$HOME/warpsite${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
# kernels compiled here ahead of time for sm_90 (benchmarks/gpu_aot.py), carried to $HOME/kcache: loaded, not compiled
[ -d "$HOME/kcache" ] && export WARP_CACHE_PATH=$HOME/kcache
out=${OUT:-/tmp}
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.memory --format=csv | tee -a "$out/gpu.txt"
# "targets": the open issues' GPU targets in the order they were prepared (12, 13, 16, 17, 18)
names=()
for name in "$@"; do
  if [ "$name" = targets ]; then
    names+=(targets-decompose targets-cage eigen targets-arap probes tests-ffd targets-skinning)
  else
    names+=("$name")
  fi
done
for name in "${names[@]}"; do
  case $name in
    tests)
      timeout 400 python3 -m pytest -q -x -k cuda tests/test_ffd.py tests/test_skinning.py \
        tests/test_shape_matching.py tests/test_mesh.py tests/test_twist.py tests/test_device.py 2>&1 | tee "$out/tests.txt" ;;
    tests-ffd)  # FFD's CUDA tests alone (after a change to its device paths)
      timeout 200 python3 -m pytest -q -k cuda tests/test_ffd.py 2>&1 | tee "$out/tests-ffd.txt" ;;
    tests-skinning)  # skinning's CUDA tests alone (after a change to its kernels)
      timeout 200 python3 -m pytest -q -k cuda tests/test_skinning.py 2>&1 | tee "$out/tests-skinning.txt" ;;
    run)
      timeout 560 python3 benchmarks/run.py --device cuda:0 --out-dir "$out" --no-results-md 2>&1 | tee "$out/run.txt" ;;
    run-quick)
      timeout 300 python3 benchmarks/run.py --device cuda:0 --quick --out-dir "$out" --no-results-md 2>&1 | tee "$out/run-quick.txt" ;;
    tests2)  # the second half's CUDA tests (operators, solves, surface, cages, skinning data)
      timeout 200 python3 -m pytest -q -k cuda tests/test_operators.py tests/test_geodesic.py tests/test_linalg.py \
        tests/test_arap.py tests/test_laplacian_editing.py tests/test_fairing.py tests/test_delta_mush.py \
        tests/test_eigen_deformation.py tests/test_cage.py tests/test_decomposition.py tests/test_bone_heat.py \
        2>&1 | tee "$out/tests2.txt" ;;
    linalg)
      timeout 150 python3 benchmarks/bench_linalg.py --device cuda:0 --sizes 100000,1000000 --backends cholespy,warp 2>&1 | tee "$out/linalg.txt" ;;
    arap)
      timeout 150 python3 benchmarks/bench_arap.py --device cuda:0 --backends scipy,cholespy,warp 2>&1 | tee "$out/arap.txt" ;;
    delta_mush)
      timeout 90 python3 benchmarks/bench_fairing.py --device cuda:0 --sizes 1000000 --only delta_mush 2>&1 | tee "$out/delta_mush.txt" ;;
    skinning-random)
      timeout 300 python3 benchmarks/bench_skinning.py --device cuda:0 --joint-order random --baseline-max 100000 2>&1 | tee "$out/skinning-random.txt" ;;
    skinning)
      timeout 400 python3 benchmarks/bench_skinning.py --device cuda:0 --baseline-max 1000000 2>&1 | tee "$out/skinning.txt" ;;
    arap-aa)  # plain against Anderson on the armadillo edit, each device backend (.gpu/aa_cuda.py, carried)
      timeout 90 python3 .gpu/aa_cuda.py cuda:0 2>&1 | tee "$out/arap-aa.txt" ;;
    targets-cage)  # 1M points with a 1k-vertex cage: coordinates and the frame
      timeout 150 python3 benchmarks/bench_cage.py --device cuda:0 --sizes 1000000 --cages 13 --methods mvc \
        --repeats 2 2>&1 | tee "$out/cage.txt" ;;
    targets-ffd)  # FFD at 1M / 10M points, host and device control points
      timeout 150 python3 benchmarks/bench_ffd.py --device cuda:0 --sizes 1000000,10000000 --numpy-max 1000000 \
        2>&1 | tee "$out/ffd.txt" ;;
    targets-arap)  # the 100k-vertex iteration (Igea, 134k), each backend
      timeout 300 python3 benchmarks/bench_arap.py --device cuda:0 --cases igea --backends scipy,cholespy,schur,warp \
        --repeats 3 2>&1 | tee "$out/arap.txt" ;;
    tests-solve)  # the CUDA tests of the solves and ARAP (after a change to a device backend)
      timeout 200 python3 -m pytest -q -k cuda tests/test_linalg.py tests/test_arap.py 2>&1 | tee "$out/tests-solve.txt" ;;
    targets-decompose)  # SSDR 100k x 100 frames x 30 bones (numpy: measured on the CPU, 10k)
      timeout 180 python3 benchmarks/bench_decompose.py --device cuda:0 --sizes 100000 --repeats 1 \
        --baseline-limit 0 2>&1 | tee "$out/decompose.txt" ;;
    targets-dynamics)
      timeout 200 python3 benchmarks/bench_shape_matching.py --device cuda:0 --modes linear,quadratic --repeats 3 \
        --numpy-max 0 2>&1 | tee "$out/shape_matching.txt" ;;
    targets-skinning)
      timeout 200 python3 benchmarks/bench_skinning.py --device cuda:0 --sizes 10000000 --influences 4 --baseline-max 0 \
        2>&1 | tee "$out/skinning.txt" ;;
    probes)  # FFD's device-control-point path with 8 points a thread; shape matching's kernels by mode
      timeout 90 python3 benchmarks/probe_ffd_blocks.py --device cuda:0 --sizes 10000000 2>&1 | tee "$out/probe_ffd.txt"
      timeout 150 python3 benchmarks/probe_shape_matching_kernels.py --device cuda:0 --clusters 1000000,125000,15625 \
        2>&1 | tee "$out/probe_sm.txt" ;;
    probe-sm)  # shape matching's kernels by mode, 1M particles, three cluster counts
      timeout 150 python3 benchmarks/probe_shape_matching_kernels.py --device cuda:0 --clusters 1000000,125000,15625 \
        2>&1 | tee "$out/probe_sm.txt" ;;
    ncu-ffd)  # Nsight Compute on FFD's 10M-point kernels: the by-value one-point kernel, then the strided one
      for c in "$HOME"/kcache/*/wp_warpdeform.kernels.space.ffd_*/*.cubin; do
        cuobjdump --dump-sass "$c" > "$out/ffd-sass.txt" 2>&1
      done
      for k in ffd_tricubic_power_kernel ffd_tricubic_power_strided_kernel; do
        timeout 200 ncu --clock-control none -k "regex:$k" --launch-skip 3 --launch-count 1 \
          --section SpeedOfLight --section LaunchStats --section Occupancy --section WarpStateStats \
          --section SchedulerStats --section ComputeWorkloadAnalysis --section MemoryWorkloadAnalysis \
          python3 benchmarks/probe_ffd_blocks.py --device cuda:0 --sizes 10000000 2>&1 | tee "$out/ncu-$k.txt"
      done ;;
    probe-lean)  # FFD's CUDA column kernels: grids, register caps, one column a thread (ffd_candidates.py); PROBE_ARGS="--match ..."
      timeout 300 python3 benchmarks/probe_ffd_lean.py --device cuda:0 --sizes 10000000 ${PROBE_ARGS:-} 2>&1 | tee "$out/probe_lean.txt" ;;
    ncu-lean)  # Nsight Compute on the library's CUDA power-form kernels (by value, shared tile), 10M points
      for k in ffd_tricubic_power_columns_kernel ffd_tricubic_power_columns_shared_kernel; do
        timeout 120 ncu --clock-control none -k "regex:$k" --launch-skip 3 --launch-count 1 \
          --section SpeedOfLight --section LaunchStats --section Occupancy --section WarpStateStats \
          --section SchedulerStats --section MemoryWorkloadAnalysis \
          python3 benchmarks/probe_ffd_lean.py --device cuda:0 --sizes 10000000 \
          --match "(deform)" 2>&1 | tee "$out/ncu-$k.txt"
      done ;;
    probe-skinning)  # LBS / DQS k=4 at 10M: the library's vertex kernels by block size, and with the grid-stride loop
      timeout 150 python3 benchmarks/probe_skinning_lean.py --device cuda:0 --sizes 10000000 2>&1 | tee "$out/probe_skinning.txt" ;;
    eigen)  # Table 1 on the device (the first run fills the eigenbasis cache: cold eigensolves)
      timeout 200 python3 benchmarks/bench_eigen.py --device cuda:0 --repeats 5 --meshes armadillo-25k 2>&1 | tee "$out/eigen.txt" ;;
    *)
      timeout 400 python3 "benchmarks/bench_$name.py" --device cuda:0 2>&1 | tee "$out/$name.txt" ;;
  esac
done
