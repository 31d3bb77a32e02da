"""Beyond the catalogue: discovery of the missing generalised force
(see :mod:`model.gap.discovery.stage`)."""
