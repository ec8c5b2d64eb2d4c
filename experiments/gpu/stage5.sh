# The minimum-tf benchmark on one GPU with the two changes that cut the search's sequential
# depth (one chunk for the whole batch, the check on a 20 ms step), against the grid with the
# same check, in about 4 minutes; then the 1 ms-check run with one chunk, to separate the two.
source experiments/gpu/setup.sh; mkdir -p $OUT
T=experiments/tf_search_verify.py; A="--n 1000 --grid-n 100 --steps 100 --method lnt --grid-chunk 50 --no-baseline"
timeout 200 python3 $T $A --chunk-size 1000 --check-dt 0.02 --tag gpu_lnt_n1000_N100_chunk1000_check20ms 2>&1 | tr '\r' '\n' | grep -v "tf search:\|tf grid" | tee $OUT/tf_search_check20ms.txt
timeout 200 python3 $T $A --chunk-size 1000 --tag gpu_lnt_n1000_N100_chunk1000 2>&1 | tr '\r' '\n' | grep -v "tf search:\|tf grid" | tee $OUT/tf_search_chunk1000.txt
cp experiments/results/tf_search_verify_gpu_lnt_n1000_N100_chunk1000*.json $OUT/ 2>/dev/null
