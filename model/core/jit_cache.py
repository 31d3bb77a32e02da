"""Where numba caches ipwec's compiled code: a folder keyed on the sources it is built from.

numba keys a cached function on the content of its own source file only, so a compiled
function that inlines code from another file (the integrator inlines the equations of motion
of :mod:`model.core.dynamics`) keeps running the old code after that other file changes,
silently. The cache folder is therefore named after a hash of every source file of the
compiled core (``model/core``, ``model/sim``) and the numba version: any change there
starts a fresh cache. ``NUMBA_CACHE_DIR`` set by the user is left alone.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["configure", "source_key"]

_HERE = Path(__file__).resolve().parent.parent  # the model package
_COMPILED = ("core", "sim")


def source_key() -> str:
    """A short hash of the compiled core's sources and the numba version."""
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for sub in _COMPILED:
        for f in sorted((_HERE / sub).glob("*.py")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def configure() -> str | None:
    """Point numba's cache at the keyed folder (before any compiled module is imported);
    returns it, or None when the user chose a cache folder or none can be made."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    import numba

    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = root / "ipwec" / "numba" / source_key()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    # numba.config sets its options as module globals at run time
    numba.config.CACHE_DIR = str(path)  # type: ignore[attr-defined]
    return str(path)
