# Produces: the verdicts' scale check on the GPU: 100,000 random scenarios with initial sway up to
#   30 deg and 30 deg/s, the default iterated planner (N = 350) in float32, every failure
#   explained (experiments/scale_check.py); the CPU's float64 run of the same script is
#   experiments/results/scale_check_float64_cpu.{json,md}.
# Script: experiments/scale_check.py --dtype float32
# Result: $OUT/scale_check_float32_$GPU.{json,md} -> experiments/results/gpu/
# Run: `N=100000 bash experiments/gpu/scale_check.sh` (OUT=<folder>, the wheels in .whl/).
source experiments/gpu/setup.sh
timeout ${LIMIT:-560} python3 experiments/scale_check.py --dtype float32 --n ${N:-100000} \
    --chunk ${CHUNK:-auto} 2>&1 | quiet | grep -v "it/s\]" | tail -20
for e in json md; do cp experiments/results/scale_check_float32_gpu.$e $OUT/scale_check_float32_$GPU.$e; done
