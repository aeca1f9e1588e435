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

from . import bekker_janosi, wrench
from .bekker_janosi import *  # noqa: F403 - the kernels, listed in bekker_janosi.__all__
from .wrench import *  # noqa: F403 - listed in wrench.__all__

__all__ = [*bekker_janosi.__all__, *wrench.__all__]
