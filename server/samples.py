"""The sample trials a new data dir starts with.

They are emulated, not shipped: the recipe below (the bench emulator's protocol for
``pendulum``, 120 s per trial, with a hidden quadratic drag on the pendulum joint for the gap
diagnosis to find) is deterministic, so every installation gets the same four trials
without 30 MB of CSV in the repository. They are made once, in a background thread, the
first time a data dir is used.
"""

from __future__ import annotations

import threading
from typing import Any

__all__ = ["RECIPE", "load_samples", "load_samples_async"]

RECIPE: dict[str, Any] = {"config": "pendulum", "seed": 11, "duration": 120.0,
          "effects": ["quadratic_drag:pendulum:c_q=0.08"]}
_MARKER = ".samples-loaded"


def load_samples(store) -> list[dict]:
    """Emulate and store the sample trials, unless this data dir already had them."""
    from .bridge import sample_trials

    marker = store.root / _MARKER
    if marker.exists():
        return []
    cfg = RECIPE["config"]
    trials = sample_trials(cfg, RECIPE["seed"], RECIPE["duration"], RECIPE["effects"])
    added = [store.add_trial(tr, f"sample {cfg} {name}") for name, tr in trials.items()]
    marker.write_text("\n".join(r["id"] for r in added) + "\n")
    return added


def load_samples_async(store) -> threading.Thread:
    """:func:`load_samples` in a daemon thread (the server answers meanwhile)."""
    th = threading.Thread(target=load_samples, args=(store,), name="ipwec-samples",
                          daemon=True)
    th.start()
    return th
