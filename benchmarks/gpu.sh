#!/usr/bin/env bash
# GPU benchmark run on the lent machine (see ../shared/GPU.md for bringing Warp there).
# Usage (in the checkout, after .gpu/setup.sh): bash benchmarks/gpu.sh run tests   (or: ffd skinning shape_matching ...)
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
out=${OUT:-/tmp}
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.memory --format=csv | tee -a "$out/gpu.txt"
for name in "$@"; do
  case $name in
    tests)
      timeout 400 python3 -m pytest -q -x -k cuda tests/test_ffd.py tests/test_skinning.py \
        tests/test_shape_matching.py tests/test_mesh.py tests/test_twist.py tests/test_device.py 2>&1 | tee "$out/tests.txt" ;;
    run)
      timeout 560 python3 benchmarks/run.py --device cuda:0 --out-dir "$out" --no-results-md 2>&1 | tee "$out/run.txt" ;;
    run-quick)
      timeout 300 python3 benchmarks/run.py --device cuda:0 --quick --out-dir "$out" --no-results-md 2>&1 | tee "$out/run-quick.txt" ;;
    skinning-random)
      timeout 300 python3 benchmarks/bench_skinning.py --device cuda:0 --joint-order random --baseline-max 100000 2>&1 | tee "$out/skinning-random.txt" ;;
    skinning)
      timeout 400 python3 benchmarks/bench_skinning.py --device cuda:0 --baseline-max 1000000 2>&1 | tee "$out/skinning.txt" ;;
    *)
      timeout 400 python3 "benchmarks/bench_$name.py" --device cuda:0 2>&1 | tee "$out/$name.txt" ;;
  esac
done
