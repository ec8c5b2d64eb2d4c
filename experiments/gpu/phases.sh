# Where the GPU batch plan's time goes (bench_phases.py): each phase of the grid-checked LNT
# plan timed apart, unfused and fused, float32, N = 350, batch 32768 and 8192; one call of
# about 3 minutes.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 150 python3 experiments/bench_phases.py --platform cuda --batch 32768 --json $OUT/bench_phases_gpu_32768.json 2>&1 | grep -v "Failed to import" | tail -20
timeout 100 python3 experiments/bench_phases.py --platform cuda --batch 8192 --json $OUT/bench_phases_gpu_8192.json 2>&1 | grep -v "Failed to import" | tail -20
