# The sway rollout in one Pallas (Triton) kernel against XLA's scan, same process, one GPU
# (issue 4, item 5's last route), float32 and float64, N = 350, in one call of about 4 minutes.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 200 python3 experiments/bench_pallas_rollout.py --platform cuda --dtype float32 --batches 8192 65536 --blocks 64 128 256 --num-warps 2 4 --json $OUT/bench_pallas_rollout_f32.json 2>&1 | grep -v "Failed to import" | tail -40
timeout 100 python3 experiments/bench_pallas_rollout.py --platform cuda --dtype float64 --batches 65536 --blocks 128 --num-warps 4 --json $OUT/bench_pallas_rollout_f64.json 2>&1 | grep -v "Failed to import" | tail -12
