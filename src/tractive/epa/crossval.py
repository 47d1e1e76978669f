"""K-fold cross-validation of the EPA builder's calibrated constants.

The constants of :data:`tractive.epa.builder.CALIBRATED` that are fitted to the calibration
set (those with a candidate ``grid``) are re-fitted on the training folds only, and the
prediction error is measured on the held-out fold, so that a constant that only fits the
sample shows:

1. every combination of the fitted constants' grid values (the *candidates*) predicts the
   whole file once (fuel economy only; cached per candidate in ``cache_dir``, so a second
   run is instant and an interrupted one resumes);
2. configurations are grouped by make and model family (the first word of the model
   name: a "911 Carrera S" and a "911 Carrera 4S" are one group), so near-identical
   configurations never sit on both sides of a split; the groups are shuffled with a fixed
   seed and dealt round-robin into ``k`` folds;
3. for each fold, the candidate with the lowest :func:`objective` on the other ``k - 1``
   folds is chosen, and its errors on the held-out fold are kept;
4. the held-out errors of all folds, pooled, give the cross-validated statistics.

The objective (lower is better) is the one the defaults were chosen with:
``median |e| + |median e|`` on warm UDDS plus the same on HWFET, in percent.
"""

from __future__ import annotations

import hashlib
import itertools
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from .testcar import CONFIG, VEHICLE_ID

SEED = 20220
OBJECTIVE_CYCLES = ("udds", "hwy")


def with_setting(a, name: str, value):
    """``a`` with one setting changed; ``"field.key"`` changes one entry of a dict field."""
    if "." in name:
        field_name, key = name.split(".", 1)
        d = dict(getattr(a, field_name))
        d[key] = value
        return replace(a, **{field_name: d})
    return replace(a, **{name: value})


def candidates(calibrated) -> list[dict]:
    """Every combination of the grid values of the fitted constants (name -> value)."""
    fitted = [c for c in calibrated if c.grid]
    if not fitted:
        return [{}]
    return [dict(zip([c.name for c in fitted], combo)) for combo in itertools.product(*[c.grid for c in fitted])]


def candidate_tag(settings: dict) -> str:
    """A short, stable file-name tag for a candidate."""
    text = ";".join(f"{k}={v!r}" for k, v in sorted(settings.items()))
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def fold_of(df: pd.DataFrame, k: int, seed: int = SEED) -> pd.Series:
    """Fold index (0..k-1) of every row, by make and model family (see module docstring)."""
    model = df["model"].fillna("").astype(str).str.strip().str.split().str[0].fillna("")
    group = df["make"].fillna("").astype(str).str.strip().str.upper() + " " + model.str.upper()
    uniq = np.array(sorted(group.unique()))
    rng = np.random.RandomState(seed)
    rng.shuffle(uniq)
    fold = {g: i % k for i, g in enumerate(uniq)}
    return group.map(fold).astype(int)


def objective(err: pd.DataFrame) -> float:
    """``median |e| + |median e|`` summed over warm UDDS and HWFET (``err_<cycle>_pct`` columns)."""
    total = 0.0
    for cyc in OBJECTIVE_CYCLES:
        e = err[f"err_{cyc}_pct"].dropna().to_numpy(float)
        if e.size == 0:
            return float("inf")
        total += float(np.median(np.abs(e)) + abs(np.median(e)))
    return total


def cross_validate(testcar, k: int, calibrated, assumptions, compare_fn: Callable[[Path], pd.DataFrame],
                   cache_dir: Path, jobs: int | None = None,
                   on_candidate: Callable[[int, int, dict], None] | None = None) -> dict:
    """Cross-validated errors; see the module docstring.

    ``compare_fn(predictions_csv)`` returns the joined comparison table (with ``err_*_pct``,
    ``family`` and ``vehicle_type``) of a predictions file. Returns ``{"folds": k,
    "candidates": n, "table": DataFrame of held-out rows, "chosen": [per-fold settings]}``.
    """
    from .predict import run_predictions

    if k < 2:
        from ..errors import InputError
        raise InputError(f"cross-validation needs at least 2 folds, found {k}", field="cv")
    cache_dir = Path(cache_dir)
    cache_dir.mkdir(parents=True, exist_ok=True)
    cands = candidates(calibrated)
    tables = []
    for i, settings in enumerate(cands):
        if on_candidate:
            on_candidate(i, len(cands), settings)
        a = assumptions
        for name, value in settings.items():
            a = with_setting(a, name, value)
        out = cache_dir / f"cv-{candidate_tag(settings)}.csv"
        run_predictions(testcar, out, jobs=jobs, assumptions=a, performance=False, hybrids=False)
        tables.append(compare_fn(out))
    keys = [VEHICLE_ID, CONFIG]
    # rows are written in completion order: align every candidate on the configuration key
    tables = [t.sort_values(keys, kind="mergesort").reset_index(drop=True) for t in tables]
    base = tables[0]
    for t in tables[1:]:
        if not t[keys].equals(base[keys]):
            raise ValueError("candidate prediction files cover different configurations")
    err_cols = [c for c in base.columns if c.startswith("err_") and c.endswith("_pct")]
    fold = fold_of(base, k)
    held, chosen = [], []
    for f in range(k):
        train = (fold != f).to_numpy()
        scores = [objective(t.loc[train, err_cols]) for t in tables]
        best = int(np.argmin(scores))
        chosen.append({"fold": f, "settings": cands[best], "train_objective": round(scores[best], 3)})
        test = tables[best].loc[~train, keys + ["family", "vehicle_type", "transmission"] + err_cols].copy()
        test["fold"] = f
        held.append(test)
    return {"folds": k, "candidates": len(cands), "table": pd.concat(held, ignore_index=True), "chosen": chosen}
