"""Every wheel-soil and wheel-to-body equation of the model, once, as compiled scalar kernels.

The rest of the project calls these kernels: the validated public API
(:mod:`qprover.terramechanics`), the plant's wheel law, the controller's kernels, the
allocators, the baseline and the studies. See ``docs/theory.md`` for the equations.
"""
