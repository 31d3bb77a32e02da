"""The gap diagnosis: :func:`model.gap.pipeline.diagnosis.diagnose` and its stages.

The driver (:mod:`~model.gap.pipeline.diagnosis`) runs the stages in order; the values they
hand each other are in :mod:`~model.gap.pipeline.stages`, the thresholds and the tests they
decide with in :mod:`~model.gap.pipeline.rules`, the name of a catalogue entry in
:mod:`~model.gap.pipeline.key`. Nothing here imports the self-check
(:mod:`model.gap.selfcheck`); only the driver imports discovery (:mod:`model.gap.discovery`),
the stage it runs when no catalogue effect closes the gap.
"""
