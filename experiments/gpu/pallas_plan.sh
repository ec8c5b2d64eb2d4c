# Produces: the fused-plan table: the whole LNT plan (nominal rollout, structured step Jacobians,
#   Gramian solve, plan rollout, grid-check residual sway of the plan and its quintic) as one
#   Pallas (Triton) kernel, jaxdp.experimental.pallas_plan, against the XLA batch plan with the
#   same grid check (plan_batch's chunk, check_dt = 0.02) in the same process, N = 350: plans/s,
#   the fraction of the card's FP32 (FP64) peak at experiments/flop_count.py's count, and the
#   kernel's plans and residual sway against XLA's.
# Script: experiments/pallas_plan.py
# Steps (each writes one JSON, also when its time limit cuts it short):
#   tune (default)   float32, batch 8192, blocks 32 / 64 / 128, 1 / 2 / 4 warps, with the XLA
#                    rows -> pallas_plan_${GPU}_f32_8192.json
#   large (default)  float32, batch 32768 (the recorded 129,600 plans/s of the unfused XLA plan),
#                    blocks 64 / 128, 2 / 4 warps, with the XLA rows
#                    -> pallas_plan_${GPU}_f32_32768.json
#   max              float32, batch 65536, kernel rows only (--no-reference: the unfused XLA
#                    plan needs more than an 80 GB card there) -> pallas_plan_${GPU}_f32_65536.json
#   f64              float64, batch 32768, block 64, 4 warps, with the XLA rows
#                    -> pallas_plan_${GPU}_f64_32768.json
# Result: $OUT/pallas_plan_${GPU}_*.json -> experiments/results/gpu/ (not yet measured: none
#   committed)
# Run: `bash experiments/gpu/pallas_plan.sh` (OUT=<folder>, the wheels in .whl/), then
#   `bash experiments/gpu/pallas_plan.sh max f64`; each step is capped at 5 min (the Triton
#   compilation of one block and warp count is not yet measured: a step cut short keeps the
#   rows it finished).
DEFAULT="tune large"
source experiments/gpu/setup.sh
S="python3 experiments/pallas_plan.py --platform cuda --steps 350"
want tune && timeout 300 $S --dtype float32 --batches 8192 --blocks 32 64 128 --num-warps 1 2 4 \
    --json $OUT/pallas_plan_${GPU}_f32_8192.json 2>&1 | quiet | tail -20
want large && timeout 240 $S --dtype float32 --batches 32768 --blocks 64 128 --num-warps 2 4 \
    --json $OUT/pallas_plan_${GPU}_f32_32768.json 2>&1 | quiet | tail -14
want max && timeout 240 $S --dtype float32 --batches 65536 --blocks 64 128 --num-warps 2 4 \
    --no-reference --json $OUT/pallas_plan_${GPU}_f32_65536.json 2>&1 | quiet | tail -10
want f64 && timeout 240 $S --dtype float64 --batches 32768 --blocks 64 --num-warps 4 \
    --json $OUT/pallas_plan_${GPU}_f64_32768.json 2>&1 | quiet | tail -10
