# Produces: the GPU figures of docs/performance.md "Iterated batches that stop when done": the
#   iterated method planned and judged by plan_batch with and without compaction
#   (compact=True, jaxdp.fleet.compaction), N = 350, float32 at batch 4096 and 16384, float64
#   at 4096; plans/s both ways, iteration counts, the passes' bucket sizes.
# Script: experiments/iterated_compaction.py
# Result: $OUT/iterated_compaction_${GPU}_f32.json, ..._f64.json -> experiments/results/gpu/
#   (not yet measured)
# Run: `bash experiments/gpu/iterated_compaction.sh` (OUT=<folder>, the wheels in .whl/).
source experiments/gpu/setup.sh
timeout 330 python3 experiments/iterated_compaction.py --platform cuda --dtypes float32 \
    --batches 4096 16384 --json $OUT/iterated_compaction_${GPU}_f32.json 2>&1 | quiet | tail -8
timeout 200 python3 experiments/iterated_compaction.py --platform cuda --dtypes float64 \
    --batches 4096 --json $OUT/iterated_compaction_${GPU}_f64.json 2>&1 | quiet | tail -4
