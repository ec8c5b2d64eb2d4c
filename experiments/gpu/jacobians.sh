# The RK4 step's Jacobians four ways against jax.jacfwd of the full step (bench_jacobians.py),
# float32 at batch 8192 and 32768, float64 at 8192; one call of about 2 minutes.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 120 python3 experiments/bench_jacobians.py --platform cuda --batches 8192 32768 --json $OUT/bench_jacobians_gpu_f32.json 2>&1 | grep -v "Failed to import" | tail -16
timeout 70 python3 experiments/bench_jacobians.py --platform cuda --dtype float64 --batches 8192 --json $OUT/bench_jacobians_gpu_f64.json 2>&1 | grep -v "Failed to import" | tail -9
