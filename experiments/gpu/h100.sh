# The headline figures of issue 4 on the card its goals name (one H100, 80 GB), in one call of
# about 8 minutes: single-maneuver latency (N = 350, 35000), LNT float32 throughput of the naive
# scan against the fused and unfused grid-check Gramian, and float32 against float64 on 1000
# random maneuvers. The unfused Gramian needs 94 GB at batch 65536 (H200), so it runs last there:
# an out-of-memory there loses no other row.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 150 python3 experiments/bench_dp.py --platform cuda --steps-list 350 35000 --repeats 5 --json $OUT/bench_dp_gpu_h100.json 2>&1 | grep -v "Failed to import" | tee $OUT/bench_dp_gpu_h100.txt
timeout 230 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations riccati gramian-grid-fused gramian-grid --batches 1 32768 65536 --repeats 2 --json $OUT/bench_batch_gpu_lnt_f32_h100.json 2>&1 | grep -v "Failed to import" | tail -30 | tee $OUT/bench_batch_gpu_lnt_f32_h100.txt
timeout 100 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations gramian --batches 1 --repeats 1 --f32-cases 1000 --f32-formulations gramian --json $OUT/bench_batch_gpu_f32check_h100.json 2>&1 | grep -v "Failed to import" | tail -12 | tee $OUT/bench_batch_gpu_f32check_h100.txt
