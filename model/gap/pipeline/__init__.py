"""The gap diagnosis and its stages (see :mod:`model.gap.pipeline.diagnosis`)."""
