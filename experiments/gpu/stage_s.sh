# The two headline GPU figures of issue 4 in about 5 minutes (for a nearly spent budget):
# LNT float32 throughput, naive scan against the grid-check fused formulation, at batch 1 and
# 65536, and the single-maneuver LQ solve at N = 35000 (Riccati scan, Gramian, associative).
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 210 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations gramian-grid-fused riccati --batches 1 65536 --repeats 2 --json $OUT/bench_batch_gpu_lnt_f32_s.json 2>&1 | tee $OUT/bench_batch_gpu_lnt_f32_s.txt
timeout 90 python3 experiments/bench_dp.py --platform cuda --steps-list 35000 --plan-steps 350 --repeats 3 --dtype float32 --json $OUT/bench_dp_gpu_s.json 2>&1 | grep -v "Failed to import" | tee $OUT/bench_dp_gpu_s.txt
