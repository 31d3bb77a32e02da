"""The held-out figure: the closure on data no decision touched, with an interval.

:func:`held_out` scores the baseline and the chosen model (and, with several effects, each
nested model: the first effect, the first two, ...) on the report parts of the validation
trials (:mod:`model.gap.pipeline.split`), which nothing in the diagnosis has looked at:
each model's free run of the whole validation trial from its start, scored from the first
sample of the report part on, against the noise floor of the whole trial.
The residual of every channel is summed in blocks of :data:`BLOCK_S` seconds against the
baseline's noise floor on that part; the closure is the noise-weighted one of
:mod:`model.gap.pipeline.scores` (each channel's energy in units of its floor's, summed),
and its interval a paired block bootstrap: the blocks (the same for every model and
channel, so that their correlation is kept) drawn with replacement :data:`DRAWS` times,
the closure recomputed, the 5 % and 95 % quantiles taken. A 10 s block is long against the
residual's correlation time (the rig's slowest modes have periods of about 1.3 and 3 s;
an unmodelled effect's residual follows them), so blocks are close to independent.
"""

from __future__ import annotations

import numpy as np

from ...core.errors import SimulationDiverged
from ...core.params import ParamSet
from ...data.evaluate import simulate_trial
from .floor import noise_floor

__all__ = ["BLOCK_S", "DRAWS", "LEVEL", "held_out", "block_energies", "bootstrap_closure"]

BLOCK_S = 10.0
DRAWS = 2000
LEVEL = 0.90


def block_energies(trials, sims: list[list], floors, channels) -> np.ndarray:
    """(models, blocks, channels, 2) array: per block of the report parts and channel, each
    model's residual energy and the floor's energy (variance x samples) there.
    ``trials``: (whole trial, first sample of its report part) pairs."""
    rows = []
    for i, (tr, start) in enumerate(trials):
        n_b = max(1, int(round(BLOCK_S / tr.dt)))
        edges = sorted(set(list(range(start, tr.n - n_b // 2, n_b)) + [tr.n]))
        for a, b in zip(edges[:-1], edges[1:]):
            row = np.zeros((len(sims), len(channels), 2))
            for c, ch in enumerate(channels):
                if not tr.has(ch):
                    continue
                y = tr.get(ch)[a:b]
                row[:, c, 1] = floors[i][ch]["variance"] * (b - a)
                for m, s in enumerate(sims):
                    r = y - s[i].channel(ch)[a:b]
                    row[m, c, 0] = float(r @ r)
            rows.append(row)
    return np.stack(rows, axis=1)  # models, blocks, channels, 2


def _weighted(e: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Sum over channels of e_c / f_c along the last axis (channels without a floor skipped)."""
    ok = f > 0
    return np.where(ok, e / np.where(ok, f, 1.0), 0.0).sum(axis=-1)


def bootstrap_closure(blocks: np.ndarray, seed: int) -> dict:
    """Point closures and ratios of every model against model 0 (the baseline), and their
    paired block-bootstrap intervals (see the module docstring)."""
    n_blocks = blocks.shape[1]
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n_blocks, size=(DRAWS, n_blocks))

    def stats(idx):
        tot = blocks[:, idx].sum(axis=-3)  # models, (draws,) channels, 2
        f = tot[0, ..., 1]
        n_ch = (f > 0).sum(axis=-1)
        w = np.stack([_weighted(tot[m, ..., 0], f) for m in range(blocks.shape[0])])
        gap = w[0] - n_ch
        with np.errstate(divide="ignore", invalid="ignore"):
            clos = np.where(gap > 0, (w[0] - w) / np.where(gap > 0, gap, 1.0), 0.0)
        return clos, w / np.maximum(n_ch, 1)

    point_c, point_r = stats(np.arange(n_blocks))
    boot_c, boot_r = stats(draws)
    q = [(1 - LEVEL) / 2, (1 + LEVEL) / 2]
    return {"closure": point_c, "closure_q": np.quantile(boot_c, q, axis=-1),
            "ratio": point_r, "ratio_q": np.quantile(boot_r, q, axis=-1)}


def held_out(config: str, trials: list, channels: list[str], baseline: ParamSet,
             models: list[tuple[str, ParamSet]], seed: int) -> dict | None:
    """The report's ``held_out`` entry (None without report parts; ``trials``: (whole
    validation trial, first sample of its report part) pairs): the baseline's
    residual against the floor and each model's closure on the report parts, with their
    intervals; ``models`` the nested models in the order their effects were added
    (label, parameters), the last the chosen one; each model's ``share_pct`` is what it
    adds to the closure of the one before."""
    if not trials:
        return None
    try:
        sims = [[simulate_trial(t, config, p) for t, _ in trials]
                for p in [baseline] + [p for _, p in models]]
    except SimulationDiverged as exc:
        return {"error": f"a model diverged on the validation trial: {exc}"}
    floors = [noise_floor(t, sims[0][i], config, baseline, seed=seed + 7000 + i)
              for i, (t, _) in enumerate(trials)]
    blocks = block_energies(trials, sims, floors, channels)
    b = bootstrap_closure(blocks, seed)
    pct = lambda x: round(100.0 * float(x), 2)  # noqa: E731
    rows, before = [], 0.0
    for m, (label, _) in enumerate(models, start=1):
        c = float(b["closure"][m])
        rows.append({"model": label, "closure_pct": pct(c),
                     "closure_interval_pct": [pct(v) for v in b["closure_q"][:, m]],
                     "share_pct": pct(c - before),
                     "residual_to_floor": round(float(b["ratio"][m]), 4)})
        before = c
    out = {
        "part": "report", "seconds": round(sum((t.n - a) * t.dt for t, a in trials), 3),
        "blocks": int(blocks.shape[1]), "block_s": BLOCK_S, "level": LEVEL,
        "baseline_residual_to_floor": round(float(b["ratio"][0]), 4),
        "baseline_residual_to_floor_interval": [round(float(v), 4) for v in b["ratio_q"][:, 0]],
        "models": rows,
        "method": f"paired block bootstrap over {BLOCK_S:g} s blocks of the report parts, "
                  f"{DRAWS} draws, {int(100 * LEVEL)} % percentile interval",
        "floor_methods": sorted({fl[ch]["method"] for fl in floors for ch in fl
                                 if isinstance(fl.get(ch), dict) and "method" in fl[ch]}),
    }
    if rows:
        out["closure_pct"] = rows[-1]["closure_pct"]
        out["closure_interval_pct"] = rows[-1]["closure_interval_pct"]
    return out
