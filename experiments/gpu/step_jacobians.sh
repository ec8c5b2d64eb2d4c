# Produces: the GPU columns of the step-Jacobian table: the RK4 step's A_k, B_k seven ways (full
#   step or split, forward or reverse mode, autodiff or closed-form boom-tip acceleration, and
#   the structured Jacobians of discretization="rk4-structured"),
#   N = 350, float32 at batch 8192 and 32768, float64 at 8192.
# Script: experiments/step_jacobians.py
# Result: $OUT/step_jacobians_${GPU}_f32.json, ..._f64.json -> experiments/results/gpu/
#   (committed: step_jacobians_h100_f32.json, step_jacobians_h100_f64.json)
# Run: `bash experiments/gpu/step_jacobians.sh` (OUT=<folder>, the wheels in .whl/); about 2 min.
source experiments/gpu/setup.sh
timeout 120 python3 experiments/step_jacobians.py --platform cuda --batches 8192 32768 \
    --json $OUT/step_jacobians_${GPU}_f32.json 2>&1 | quiet | tail -16
timeout 70 python3 experiments/step_jacobians.py --platform cuda --dtype float64 --batches 8192 \
    --json $OUT/step_jacobians_${GPU}_f64.json 2>&1 | quiet | tail -9
