"""jaxcontinuum: a differentiable JAX engine for the mechanics of continuum robots."""

import importlib.metadata

from . import arc as arc, export as export, lumped as lumped, presets as presets, rod as rod, vertebra as vertebra
from ._batch import compiled_chunk_size as compiled_chunk_size, solve_batch as solve_batch
from ._cache import disable_cache as disable_cache, enable_cache as enable_cache
from ._calibrate import (
    aligned_rmse as aligned_rmse,
    calibrate as calibrate,
    CalibrationResult as CalibrationResult,
    MountedModel as MountedModel,
)
from ._data import (
    load_motion_csv as load_motion_csv,
    motion_direction as motion_direction,
    select_samples as select_samples,
)
from ._ik import (
    line_targets as line_targets,
    PathResult as PathResult,
    resolved_rate_step as resolved_rate_step,
    track_path as track_path,
)
from ._jacobian import actuation_jacobian as actuation_jacobian, equilibrium_jacobian as equilibrium_jacobian
from ._model import (
    AbstractEquilibriumModel as AbstractEquilibriumModel,
    ForwardModeJacobian as ForwardModeJacobian,
    supplies as supplies,
)
from ._scheduling import cpu_workers as cpu_workers
from ._solution import default_tol as default_tol, RESULTS as RESULTS, Solution as Solution
from ._solve import residual_jacobians as residual_jacobians, solve as solve
from ._solver.broyden import Broyden as Broyden
from ._sweep import (
    auto_chunk_size as auto_chunk_size,
    load_sweep as load_sweep,
    sample_tensions as sample_tensions,
    sweep as sweep,
)
from ._trajectory import optimise_trajectory as optimise_trajectory, TrajectoryResult as TrajectoryResult
from .rod import RodLoads as RodLoads, TendonRobot as TendonRobot

__version__ = importlib.metadata.version("jaxcontinuum")
