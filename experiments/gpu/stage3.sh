source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 330 python3 experiments/tf_search_verify.py --n 200 --steps 350 --grid-chunk 32 --tag gpu_iterated_n200_N350 2>&1 | tee $OUT/verify200.txt
cp experiments/results/tf_search_verify_gpu_iterated_n200_N350.json $OUT/ 2>/dev/null
timeout 200 python3 -m jaxdp tf-search --maneuver A B C --evaluate mjx --no-progress --out $OUT/tfmin_abc --json $OUT/tf_search_abc_mjx.json 2>&1 | tail -12
