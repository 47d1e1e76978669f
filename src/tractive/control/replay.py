"""Replay a logged drive in exactly its state sequence (the validation of Table 6-1).

The log is read by the energy analysis's measurement reader (any schema CSV, a mapped CSV
or an OBD-II log). Its gear, converter clutch state (``lockup``: 0 open, 1 applied,
between: controlled slip) and cylinder mode (``cylinder_mode``: 0 all, 1 deactivated)
pick one state of the reverse model's StateTable per sample - where the gear is not
logged it is inferred from rpm/speed, as the energy analysis does - and the reverse
model's fuel along that sequence is set against the measured fuel. Samples excluded by
the reader (gaps) carry no weight in either sum.

**Steps with a state change.** The reverse model's table (the DP's costs) puts a whole
step in one state: its engine speed and inertia come from the state's own coupling at
both ends of the step (:mod:`tractive.timestep`), as if the engine had already been in
the new gear at t_{k-1}. A logged drive does not jump: across the step of a shift the
engine runs from the old state's speed at t_{k-1} to the new state's at t_k, and
spinning it up (or down) is work, 1/2 J (omega_k^2 - omega_{k-1}^2), that the
per-state table omits - on UDDS at a 1 s step about 1 % of the fuel, falling with the
step. That path-consistent account is the physically better one (it conserves energy,
and it is what the energy analysis and ``energy-generate`` use), so on a step whose
replayed state differs from the previous step's the replay takes the engine map's fuel
at the path-consistent operating point: the energy accounting
(:func:`tractive.energy.accounting.analyse`) run on the replayed path's own engine and
turbine speeds at the instants t_k (the table's end-of-step speeds of each sample's
state, so the measured speeds do not enter). Every other step keeps the table's fuel,
and deactivated steps keep it too (the accounting's map is the full engine's). A DP
solution's sequence therefore replays to the DP's fuel plus the shift-inertia work the
DP's per-state costs leave out; ``simulated_fuel_table_g`` reports the table-only sum.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..cycles import DriveCycle
from ..energy.accounting import AnalysisOptions, drive_state, measured_fuel
from ..energy.measurement import Measurement
from ..energy.powerflow import LOCKED, SLIP
from ..optimize.result import Fuel, mpg
from ..reverse import DemandOptions, demand
from ..reverse.table import OK, REASONS, StateTable


@dataclass
class ReplayResult:
    table: StateTable
    measurement: Measurement
    path: np.ndarray
    weight_s: np.ndarray
    simulated_g_per_s: np.ndarray
    measured_g_per_s: np.ndarray
    fuel_source: str
    neutral_moving_steps: int
    notes: list[str] = field(default_factory=list)
    density_kg_per_l: float = 0.743
    table_g_per_s: np.ndarray | None = None       # the table's fuel along the path (no shift-inertia term)

    @property
    def simulated_fuel_g(self) -> float:
        return float(np.sum(self.simulated_g_per_s * self.weight_s))

    @property
    def measured_fuel_g(self) -> float:
        return float(np.sum(self.measured_g_per_s * self.weight_s))

    @property
    def distance_m(self) -> float:
        return float(np.sum(self.table.mean_speed_mps * self.weight_s))

    @property
    def reason(self) -> np.ndarray:
        return self.table.reason[np.arange(self.path.size), self.path]

    def summary(self) -> dict:
        sim, meas = self.simulated_fuel_g, self.measured_fuel_g
        fuel = Fuel(density_kg_per_l=self.density_kg_per_l)
        bad = int(np.count_nonzero((self.reason != OK) & (self.weight_s > 0)))
        sp = self.table.states
        w = self.weight_s
        counts: dict[str, int] = {}
        for r in self.reason[(self.reason != OK) & (w > 0)]:
            counts[REASONS[int(r)]] = counts.get(REASONS[int(r)], 0) + 1
        return {
            "vehicle": self.table.vehicle_name, "data": self.measurement.source,
            "status": "ok" if bad == 0 else "infeasible_steps",
            "samples": int(self.path.size), "duration_s": round(float(np.sum(w)), 2),
            "distance_mi": round(self.distance_m / 1609.344, 4),
            "measured_fuel_g": round(meas, 2), "simulated_fuel_g": round(sim, 2),
            "simulated_fuel_table_g": round(float(np.sum((self.simulated_g_per_s if self.table_g_per_s is None
                                                         else self.table_g_per_s) * w)), 2),
            "residual_g": round(sim - meas, 2), "residual_pct": round(100.0 * (sim / meas - 1.0), 2) if meas > 0 else None,
            "measured_mpg": _finite(mpg(self.distance_m, meas, fuel)), "simulated_mpg": _finite(mpg(self.distance_m, sim, fuel)),
            "fuel_source": self.fuel_source,
            "infeasible_steps": bad, "infeasible_reasons": counts,
            "neutral_moving_steps": self.neutral_moving_steps,
            "time_in_gear_s": {int(g): round(float(w[sp.gear[self.path] == g].sum()), 2)
                               for g in range(1, sp.n_gears + 1)},
            "notes": self.notes,
        }

    def to_dataframe(self) -> pd.DataFrame:
        t, sp = self.table, self.table.states
        return pd.DataFrame({"time_s": t.time_s, "speed_mph": t.speed_mps / 0.44704,
                             "state": [sp.label(int(s)) for s in self.path], "weight_s": self.weight_s,
                             "measured_fuel_g_per_s": self.measured_g_per_s,
                             "simulated_fuel_g_per_s": self.simulated_g_per_s,
                             "measured_engine_speed_rpm": self.measurement.engine_speed_rpm,
                             "simulated_engine_speed_rpm": t.engine_speed_rpm[np.arange(self.path.size), self.path],
                             "reason": [REASONS[int(r)] for r in self.reason]})


def _finite(x: float):
    return round(float(x), 3) if np.isfinite(x) else None


def replay(vehicle, m: Measurement, options: DemandOptions | None = None) -> ReplayResult:
    """Evaluate the logged state sequence of ``m`` through the reverse model."""
    st, notes = drive_state(vehicle, m, AnalysisOptions())
    fuel_spec = m.settings.fuel
    meas, _, source, fnotes = measured_fuel(m, vehicle, fuel_spec)
    notes = list(m.notes) + notes + [n for n in fnotes if "combustion efficiency" not in n]
    w = m.weight_s
    cycle = DriveCycle(Path(m.source).stem, m.time_s, m.speed_mps, np.asarray(st.grade, float), source=m.source)
    table = demand(vehicle, cycle, options)
    sp = table.states
    modes = sp.converter_modes
    g = np.asarray(st.gear, int).copy()
    moving = table.speed_mps > 0
    neutral = moving & (g == 0)
    last = 1
    for k in range(g.size):                 # neutral while moving: the last engaged gear
        if g[k] == 0:
            g[k] = last if moving[k] else 1
        else:
            last = g[k]
    if "open" in modes:
        conv = np.where(st.mode == LOCKED, "locked", np.where(st.mode == SLIP, "slip", "open"))
    else:
        conv = np.full(g.size, modes[0])
    cyl = np.zeros(g.size, dtype=int)
    if m.has("cylinder_mode"):
        if len(sp.cylinder_modes) < 2:
            if np.any(m.channels["cylinder_mode"] > 0.5):
                notes.append("the log shows deactivated cylinders but the vehicle has no deactivation hardware: "
                             "replayed with all cylinders")
        else:
            cyl = (m.channels["cylinder_mode"] > 0.5).astype(int)
    path = np.array([sp.index(int(g[k]), str(conv[k]), sp.cylinder_modes[int(cyl[k])]) for k in range(g.size)],
                    dtype=np.int64)
    sim_table = table.fuel_g_per_s[np.arange(g.size), path]
    sim = _path_consistent_fuel(vehicle, m, table, path, sim_table, cyl)
    if neutral.any():
        notes.append(f"{int(neutral.sum())} moving samples in neutral: replayed in the last engaged gear")
    return ReplayResult(table, m, path, w, sim, np.asarray(meas, float), source, int(neutral.sum()), list(dict.fromkeys(notes)),
                        fuel_spec.density_kg_per_l, sim_table)


def _path_consistent_fuel(vehicle, m: Measurement, table: StateTable, path: np.ndarray, sim_table: np.ndarray,
                          cyl: np.ndarray) -> np.ndarray:
    """The table's fuel, except on steps whose state differs from the previous step's (module
    docstring): there the engine map's fuel at the path-consistent operating point."""
    n = path.size
    change = np.zeros(n, dtype=bool)
    change[1:] = path[1:] != path[:-1]
    change &= ~np.asarray(m.segment_start, bool) & (table.speed_mps > 0) & (cyl == 0)
    if not change.any():
        return sim_table
    from dataclasses import replace

    from ..energy.accounting import analyse
    k = np.arange(n)
    n_e = table.engine_speed_end_rpm[k, path]
    ch = dict(m.channels)
    if "turbine_speed" in ch:               # the turbine's end-of-step speed follows the vehicle's in a gear
        v_bar = table.mean_speed_mps
        ch["turbine_speed"] = np.where(v_bar > 0, table.turbine_speed_rpm[k, path] * table.speed_mps
                                       / np.where(v_bar > 0, v_bar, 1.0), 0.0)
    own = replace(m, engine_speed_rpm=n_e, channels=ch)
    fuel_map = analyse(vehicle, own, AnalysisOptions()).frame["fuel_map_g_per_s"].to_numpy()
    return np.where(change & np.isfinite(fuel_map), fuel_map, sim_table)


def plot_replay(res: ReplayResult, path) -> None:
    """Measured and simulated fuel rate and cumulative fuel over time (cf. Fig. 6-4)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..report.output import save_figure
    t = res.table.time_s
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    ax1.plot(t, res.measured_g_per_s, lw=0.8, label="measured")
    ax1.plot(t, res.simulated_g_per_s, lw=0.8, label="simulated (logged states)")
    ax1.set_ylabel("fuel (g/s)")
    ax1.legend()
    ax2.plot(t, np.cumsum(res.measured_g_per_s * res.weight_s), label="measured")
    ax2.plot(t, np.cumsum(res.simulated_g_per_s * res.weight_s), label="simulated")
    ax2.set_ylabel("cumulative fuel (g)")
    ax2.set_xlabel("time (s)")
    s = res.summary()
    ax1.set_title(f"{s['vehicle']} replay of {Path(s['data']).name}: residual {s['residual_g']:+.0f} g "
                  f"({s['residual_pct']:+.2f} %)" if s["residual_pct"] is not None else "replay")
    save_figure(fig, path, (ax1, ax2))
