"""Fixtures for every test, and how the suite spreads over the machine's cores.

With pytest-xdist (``-n N --dist loadgroup``; the default run is one process):
each test goes to whichever worker is free, except tests that share a module-wide fixture
(a live server, a browser, a Dask cluster, a diagnosis several tests read): those of one
module stay on one worker, so the fixture is made once, as in a single process.
"""

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def _module_fixtures(item) -> bool:
    """Whether ``item`` uses a fixture made once per module."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(d.scope == "module" for defs in info.name2fixturedefs.values() for d in defs)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is None and _module_fixtures(item):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
