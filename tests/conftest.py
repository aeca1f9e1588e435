"""Test-suite settings shared by every module.

Hypothesis runs **derandomized** by default (the ``ci`` profile): each property draws
the same examples on every run, so ``make test`` and CI give the same verdict on the same
code, and a failure reproduces. To search new examples, as when changing a property or
the code under it, run ``HYPOTHESIS_PROFILE=explore make test`` (random draws, each
test's own number of examples) and fix what it finds, or pin it with an ``@example``.
The ``mutants`` profile, which ``tools/mutants.py`` uses, draws the same examples as
``ci`` and does not shrink a failure.
"""

from __future__ import annotations

import os

from hypothesis import Phase, settings

settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
# tools/mutants.py: the ci draws without shrinking (a killed mutant needs only the first
# failure, and shrinking against a slow reference can outlast the run's timeout)
settings.register_profile("mutants", derandomize=True, database=None,
                          phases=[Phase.explicit, Phase.reuse, Phase.generate])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
