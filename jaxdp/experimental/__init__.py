"""What is measured or opt-in, not the planner's default path.

`pallas_rollout`: the sway rollout as one Pallas (Triton) GPU kernel, its state in registers
(`experiments/pallas_vs_scan_rollout.py` times it against XLA's scan).

`pallas_plan`: the whole LNT plan (nominal rollout, structured step Jacobians, Gramian solve,
plan rollout and the grid check's residual sway) as one Pallas kernel, batched over maneuvers;
`PlannerConfig(method="lnt", kernel="pallas")` selects it in `jaxdp.plan` and
`jaxdp.plan_batch` (`experiments/pallas_plan.py` times it against the XLA batch plan).
"""
