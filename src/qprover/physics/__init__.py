"""Every equation of the model, once, as compiled scalar kernels.

* :mod:`qprover.physics.bekker_janosi`: the paper's wheel-soil model, Eqs. 1-6 (slip and
  its partials, Bekker sinkage and compaction, Janosi traction with its series branch and
  its inverse, the lateral force and its relaxation);
* :mod:`qprover.physics.wrench`: the wheel-to-body maps of the allocation (the lateral
  moment ``A_l F_l`` of Eq. 18, the Eq. 20 split).

The rest of the project calls these kernels: the validated public API
(:mod:`qprover.terramechanics`), the plant's wheel law, the controller's kernels, the
allocators, the baseline and the studies. See ``docs/theory.md`` for the equations as
implemented.
"""

from .bekker_janosi import (
    ROLL_GROUND,
    ROLL_MAX,
    ROLL_RIM,
    SERIES_X,
    bekker_normal_force,
    compaction_resistance,
    contact_length,
    invert_shear_fraction,
    janosi_traction,
    lateral_force,
    max_shear_force,
    relax_lateral,
    rolling_speed,
    shear_fraction,
    slip,
    slip_partials,
)
from .wrench import eq20_split, lateral_moment

__all__ = [
    "ROLL_GROUND",
    "ROLL_MAX",
    "ROLL_RIM",
    "SERIES_X",
    "bekker_normal_force",
    "compaction_resistance",
    "contact_length",
    "eq20_split",
    "invert_shear_fraction",
    "janosi_traction",
    "lateral_force",
    "lateral_moment",
    "max_shear_force",
    "relax_lateral",
    "rolling_speed",
    "shear_fraction",
    "slip",
    "slip_partials",
]
