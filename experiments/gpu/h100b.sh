# Issue 4's remaining H100 rows (after h100.sh and next.sh): the fused grid-check Gramian at
# batch 8192 and 65536, and diffilqrax at batch 1024 against both jaxdp iterated formulations
# with dlqr-seq and dlqr-par in the same run.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 110 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations gramian-grid-fused --batches 8192 65536 --repeats 2 --json $OUT/bench_batch_gpu_lnt_f32_fused_h100.json 2>&1 | grep -v "Failed to import" | tail -8
timeout 270 python3 experiments/bench_diffilqrax.py --platform cuda --batch 1024 --dtype float32 --solvers jaxdp-iterated jaxdp-iterated-gramian-fused dlqr-seq dlqr-par --max-seconds 230 --out $OUT/bench_diffilqrax_gpu_1024_all_h100.json 2>&1 | grep -v "Failed to import" | tail -20
