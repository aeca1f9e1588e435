"""The predictive layer: the planar prediction model and the horizon QP of the
``predictive/<allocator>`` stacks (:mod:`qprover.control.predictive`).

* :mod:`qprover.predictive.model`: the rover's planar model with its force envelope
  (compiled kernels on :mod:`qprover.physics`), its rollout and its Jacobians;
* :mod:`qprover.predictive.mpc`: the LTV-MPC QP (sparse or condensed), its fixed
  patterns and the compiled kernels that fill its values.
"""

from .model import NU, NX, ModelPrm, model_step, pack_prm, rollout, step_jacobians
from .mpc import (
    DEFAULT_OSQP,
    FORMULATIONS,
    CondensedStructure,
    SparseStructure,
    fill_condensed,
    fill_sparse,
    linearise,
)

__all__ = [
    "DEFAULT_OSQP",
    "FORMULATIONS",
    "NU",
    "NX",
    "CondensedStructure",
    "ModelPrm",
    "SparseStructure",
    "fill_condensed",
    "fill_sparse",
    "linearise",
    "model_step",
    "pack_prm",
    "rollout",
    "step_jacobians",
]
