# The most needed GPU figures of issue 4 in one call of about 7 minutes (for a short budget):
# single-maneuver latency (N = 350, 35000), LNT float32 throughput, naive scan against the
# grid-check fused formulation, and float32 against float64 on 1000 random maneuvers.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 150 python3 experiments/bench_dp.py --platform cuda --steps-list 350 35000 --repeats 5 --json $OUT/bench_dp_gpu.json 2>&1 | grep -v "Failed to import" | tee $OUT/bench_dp_gpu.txt
timeout 170 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations riccati gramian-grid-fused gramian-grid --batches 1 65536 --repeats 2 --json $OUT/bench_batch_gpu_lnt_f32.json 2>&1 | tee $OUT/bench_batch_gpu_lnt_f32.txt
timeout 100 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations gramian --batches 1 --repeats 1 --f32-cases 1000 --f32-formulations gramian --json $OUT/bench_batch_gpu_f32check.json 2>&1 | tee $OUT/bench_batch_gpu_f32check.txt
