source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 400 python3 experiments/tf_search_verify.py --n 1000 --steps 350 --grid-chunk 32 --no-baseline --tag gpu_iterated_n1000_N350 2>&1 | tee $OUT/bench1000.txt
cp experiments/results/tf_search_verify_gpu_iterated_n1000_N350.json $OUT/ 2>/dev/null
timeout 150 python3 experiments/bench_diffilqrax.py --platform cuda --batch 1 64 1024 --dtype float32 float64 --out $OUT/bench_diffilqrax_gpu.json 2>&1 | tail -30
