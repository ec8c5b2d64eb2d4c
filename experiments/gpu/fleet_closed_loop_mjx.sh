# Produces: the closed-loop fleet study in MJX on the GPU, float64: random scenarios (payload
#   250-1500 kg unknown to the plans, servos 2-8 Hz, 0.1 deg sensor noise one tick late), every
#   method (quintic, shapers, nominal and robust plans, TV-LQR feedback, replanning with and
#   without the payload estimate) run through `execute_controller(sim="mjx")`, plus maneuver B
#   against the payload; the C MuJoCo run of the same study is
#   experiments/results/fleet_closed_loop.json.
# Script: experiments/fleet_closed_loop.py --sim mjx
# Result: $OUT/fleet_closed_loop_mjx_$GPU.{json,md,png} -> experiments/results/gpu/ (and, written
#   after every method, fleet_closed_loop_mjx_partial_$GPU.json: the runs done if time ran out)
# Run: `N=1000 bash experiments/gpu/fleet_closed_loop_mjx.sh` (OUT=<folder>, the wheels in
#   .whl/); N scenarios (default 1000).
source experiments/gpu/setup.sh
timeout ${LIMIT:-560} python3 experiments/fleet_closed_loop.py --sim mjx --n ${N:-1000} \
    --chunk ${CHUNK:-1024} 2>&1 | quiet | grep -v "it/s\]" | tail -40
for e in json md; do cp experiments/results/fleet_closed_loop_mjx.$e $OUT/fleet_closed_loop_mjx_$GPU.$e; done
cp experiments/figures/fleet_closed_loop_mjx_B.png $OUT/fleet_closed_loop_mjx_$GPU.png
cp experiments/results/fleet_closed_loop_mjx_partial.json $OUT/fleet_closed_loop_mjx_partial_$GPU.json
