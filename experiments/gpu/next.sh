# The GPU figures still missing after 2026-12-13, in one call of under 10 minutes (one GPU):
# the tf search with one chunk and the 20 ms check against its grid (issue 5's GPU finding),
# the batch sweep at intermediate sizes and against N (issue 4, item 7), and diffilqrax at batch 1024 against
# the fused Gramian and dlqr-par (issue 4, item 5). Each step has its own time limit and writes
# its JSON under $OUT even when cut short.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 170 python3 experiments/tf_search_verify.py --n 1000 --grid-n 100 --steps 100 --method lnt --grid-chunk 50 --no-baseline --chunk-size 1000 --check-dt 0.02 --tag gpu_lnt_n1000_N100_chunk1000_check20ms 2>&1 | tr '\r' '\n' | grep -v "tf search:\|tf grid" | tee $OUT/tf_search_check20ms.txt
cp experiments/results/tf_search_verify_gpu_lnt_n1000_N100_chunk1000_check20ms.json $OUT/ 2>/dev/null
timeout 120 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations riccati gramian gramian-fused gramian-grid-fused --batches 1024 8192 --repeats 2 --json $OUT/bench_batch_gpu_lnt_f32_mid.json 2>&1 | tee $OUT/bench_batch_gpu_lnt_f32_mid.txt
timeout 120 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations riccati gramian-grid-fused --batches 8192 --steps-list 100 1000 --repeats 2 --json $OUT/bench_batch_gpu_lnt_f32_vsN.json 2>&1 | tee $OUT/bench_batch_gpu_lnt_f32_vsN.txt
timeout 140 python3 experiments/bench_diffilqrax.py --platform cuda --batch 1024 --dtype float32 --solvers jaxdp-iterated-gramian-fused dlqr-par --max-seconds 90 --out $OUT/bench_diffilqrax_gpu_1024.json 2>&1 | grep -v "Failed to import" | tail -14
