"""Beyond the catalogue: discovery of the missing generalised force (docs/effects.md).

When no catalogue effect explains a significant gap (or the accepted one leaves more than a
third of it), the missing force is looked for as an extra torque on one joint, a sum of at
most :data:`~model.gap.discovery.signatures.MAX_SELECTED` terms of the library
(:mod:`model.core.terms`): the terms' signatures around the baseline and their stepwise
selection (:mod:`~model.gap.discovery.signatures`), the leading term sets re-identified and
the one taken, its errors and closest catalogue effect (:mod:`~model.gap.discovery.findings`),
the residual force from measured states beside it (:mod:`~model.gap.discovery.force_check`);
:mod:`~model.gap.discovery.stage` runs them as a stage of the diagnosis. The result is the
report's ``discovery`` entry; the verdict is left as it was.
"""
