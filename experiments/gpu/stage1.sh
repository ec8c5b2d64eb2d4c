# The GPU figures still to measure (issues 4 and 5), in calls of under 10 min each. On the device:
#   carry [".whl"] (wheels: mujoco, mujoco-core, mujoco-mjx, glfw, pyopengl, trimesh, diffilqrax,
#   jaxopt; .whl/opt: optax, chex, tqdm, etils, absl-py, toolz, matplotlib and its needs),
#   command: bash experiments/gpu/stageN.sh; results land in $OUT.
source experiments/gpu/setup.sh; mkdir -p $OUT
timeout 230 python3 experiments/bench_dp.py --platform cuda --repeats 5 --json $OUT/bench_dp_gpu.json 2>&1 | grep -v "Failed to import" | tee $OUT/bench_dp_gpu.txt
timeout 320 python3 experiments/bench_batch.py --platform cuda --dtype float32 --methods lnt --formulations riccati gramian gramian-grid gramian-grid-fused --batches 1 8192 65536 --repeats 3 --json $OUT/bench_batch_gpu_lnt_f32.json 2>&1 | tee $OUT/bench_batch_gpu_lnt_f32.txt
