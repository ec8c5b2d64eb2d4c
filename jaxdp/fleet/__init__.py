"""Many maneuvers at once: scenarios, batch planning, evaluation in the simulator, sweeps.

`scenarios`: seeded random batches and grids of cases (`Scenarios`); `batch`: `plan_batch`,
every case planned and judged, in chunks over the devices (`jaxdp.batching`); `evaluation`:
a batch of plans and their quintics executed in the simulator (open loop, or through a
controller against payloads the plans were not told); `sweep`: resumable sweeps
written chunk by chunk (`jaxdp sweep`).
"""

from .batch import STATUS as STATUS
from .batch import BatchResult as BatchResult
from .batch import auto_chunk_size as auto_chunk_size
from .batch import plan_batch as plan_batch
from .batch import summarize as summarize
from .evaluation import evaluate_batch as evaluate_batch
from .evaluation import evaluate_controlled_batch as evaluate_controlled_batch
from .scenarios import RandomScenarios as RandomScenarios
from .scenarios import Scenarios as Scenarios
from .scenarios import Workspace as Workspace
from .scenarios import grid_scenarios as grid_scenarios
from .scenarios import random_scenarios as random_scenarios
from .scenarios import stack_maneuvers as stack_maneuvers
from .sweep import SweepMismatch as SweepMismatch
from .sweep import SweepSettings as SweepSettings
from .sweep import load_sweep as load_sweep
from .sweep import run_sweep as run_sweep
