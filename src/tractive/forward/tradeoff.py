"""Final-drive ratio trade-off: fuel economy against acceleration (section 7.5.2, Fig. 7-18).

For each axle ratio the DP optimizer gives the UDDS (FTP city) and HWFET (FTP highway)
fuel economy, combined by eq. 7-15, and the forward WOT model gives the 0-60 mph time.
Plotted against each other the points form the "hook" of Fig. 7-18.

Near-optimal ratio (our definition of the dissertation's "no appreciable gain" rule):
normalise both axes over the sweep to [0, 1] with 1 the best (highest combined mpg,
lowest 0-60 time), keep the Pareto-optimal ratios (no other ratio is at least as good on
both and better on one), and pick the one closest (Euclidean) to the utopia point (1, 1)
where the best fuel economy and the best 0-60 time of the sweep would meet. Ratios that do
not reach 60 mph in the run are not candidates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

from ..errors import InputError
from ..ranges import RANGE_STOP_TOLERANCE, parse_values  # noqa: F401 (re-exported)
from .performance import run_wot
from .result import rounded

FTP_CITY_WEIGHT = 0.55
FTP_HIGHWAY_WEIGHT = 0.45
MAX_RATIOS = 200


def combined_mpg(city_mpg, highway_mpg):
    """FTP combined fuel economy, 1 / (0.55 / city + 0.45 / highway) (eq. 7-15)."""
    c = np.asarray(city_mpg, float)
    h = np.asarray(highway_mpg, float)
    return 1.0 / (FTP_CITY_WEIGHT / c + FTP_HIGHWAY_WEIGHT / h)


def parse_final_drives(text: str, field_name: str = "final-drives") -> list[float]:
    """Axle ratios from ``start:stop:step`` or ``a,b,c`` (see :func:`tractive.ranges.parse_values`)."""
    return parse_values(text, field_name, what="final drive ratios", limit=MAX_RATIOS)


def pareto_mask(mpg, t_0_60_s) -> np.ndarray:
    """True where no other point has mpg >= and time <= with one strictly better (NaN times excluded)."""
    y = np.asarray(mpg, float)
    x = np.asarray(t_0_60_s, float)
    ok = np.isfinite(x) & np.isfinite(y)
    mask = np.zeros(y.size, dtype=bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (y >= y[i]) & (x <= x[i]) & ((y > y[i]) | (x < x[i]))
        mask[i] = not dominated.any()
    return mask


def near_optimal_index(mpg, t_0_60_s) -> int | None:
    """Index of the Pareto point closest to the utopia point after normalising both axes (module doc)."""
    y = np.asarray(mpg, float)
    x = np.asarray(t_0_60_s, float)
    front = pareto_mask(y, x)
    if not front.any():
        return None
    ok = np.isfinite(x) & np.isfinite(y)
    ys, xs = y[ok], x[ok]
    gy = (y - ys.min()) / max(ys.max() - ys.min(), 1e-12)        # 1 = best fuel economy
    gx = (xs.max() - x) / max(xs.max() - xs.min(), 1e-12)        # 1 = quickest
    d = np.where(front, np.hypot(1.0 - gy, 1.0 - gx), np.inf)
    return int(np.argmin(d))


@dataclass
class TradeoffResult:
    """One row per axle ratio, plus the near-optimal ratio."""

    vehicle_name: str
    rows: list[dict]
    near_optimal_index: int | None
    elapsed_ms: float = 0.0
    results: list = field(default_factory=list, repr=False)   # PerformanceResult per ratio

    @property
    def near_optimal(self) -> dict | None:
        return None if self.near_optimal_index is None else self.rows[self.near_optimal_index]

    @property
    def near_optimal_ratio(self) -> float | None:
        return None if self.near_optimal is None else self.near_optimal["final_drive"]

    def to_dataframe(self) -> pd.DataFrame:
        import pandas as pd       # only here: the study workers import this module for combined_mpg
        return pd.DataFrame(self.rows)

    def summary(self) -> dict:
        return {"vehicle": self.vehicle_name, "near_optimal_final_drive": self.near_optimal_ratio,
                "near_optimal_rule": "Pareto point nearest the normalised utopia point (best mpg, best 0-60)",
                "rows": self.rows, "elapsed_ms": round(self.elapsed_ms, 3)}


def sweep_final_drives(vehicle, ratios, *, start="idle", on_step: Callable[[float], None] | None = None,
                       optimize=None) -> TradeoffResult:
    """Fuel economy (eq. 7-15, DP optimizer) and WOT performance for each axle ratio.

    ``optimize(vehicle, cycle) -> Solution`` defaults to :func:`tractive.api.optimize`.
    ``on_step(ratio)`` is called after each ratio (progress bars).
    """
    import time

    if optimize is None:
        from .. import api
        optimize = api.optimize
    t0 = time.perf_counter()
    rows, results = [], []
    for fd in ratios:
        if not (isinstance(fd, (int, float)) and math.isfinite(fd) and fd > 0):
            raise InputError(f"final drive ratio must be positive, found {fd!r}", field="final_drive")
        veh = vehicle.modified(**{"final_drive.ratio": float(fd)})
        su, sh = optimize(veh, "udds"), optimize(veh, "hwfet")
        udds, hwy = float(su.mpg), float(sh.mpg)
        bad = int(np.size(getattr(su, "infeasible_steps", ()))) + int(np.size(getattr(sh, "infeasible_steps", ())))
        perf = run_wot(veh, start=start)
        results.append(perf)
        rows.append({
            "final_drive": round(float(fd), 4),
            "udds_mpg": round(udds, 3),
            "hwfet_mpg": round(hwy, 3),
            "combined_mpg": round(float(combined_mpg(udds, hwy)), 3),
            "t_0_30_mph_s": rounded(perf.t_0_30_mph_s),
            "t_0_60_mph_s": rounded(perf.t_0_60_mph_s),
            "quarter_mile_s": rounded(perf.quarter_mile_s),
            "performance_ranking_s": rounded(perf.performance_ranking_s),
            "status": "ok" if bad == 0 else "infeasible",
            "infeasible_steps": bad,
        })
        if on_step is not None:
            on_step(fd)
    mpg = [r["combined_mpg"] if r["status"] == "ok" else np.nan for r in rows]   # infeasible: not on the front
    t60 = [np.nan if r["t_0_60_mph_s"] is None else r["t_0_60_mph_s"] for r in rows]
    front = pareto_mask(mpg, t60)
    best = near_optimal_index(mpg, t60)
    for i, r in enumerate(rows):
        r["pareto"] = bool(front[i])
        r["near_optimal"] = i == best
    return TradeoffResult(vehicle.name, rows, best, (time.perf_counter() - t0) * 1000.0, results)
