"""Solution of the optimizer and the high-level :func:`solve`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import time
from dataclasses import dataclass, field

import numpy as np

if TYPE_CHECKING:   # pandas is imported where a frame is made, off the start-up path
    import pandas as pd

from ..errors import InputError
from ..reverse.table import OK, REASONS, StateTable
from ..units import GALLON_TO_L, MILE_TO_M
from .rules import HARD_PENALTY_G, Rules, compile_graph, entry_conditions, step_costs
from .solver import solve_arrays


@dataclass(frozen=True)
class Fuel:
    """Fuel properties; defaults are U.S. certification gasoline (Tier 2 E0)."""

    density_kg_per_l: float = 0.743
    lhv_mj_per_kg: float = 42.9

    def gallons(self, fuel_g: float) -> float:
        return fuel_g / 1000.0 / self.density_kg_per_l / GALLON_TO_L


def mpg(distance_m: float, fuel_g: float, fuel: Fuel = Fuel()) -> float:
    gal = fuel.gallons(fuel_g)
    return float("nan") if gal <= 0 else (distance_m / MILE_TO_M) / gal


@dataclass
class Solution:
    """Optimal state sequence and its metrics."""

    table: StateTable
    rules: Rules
    path: np.ndarray            # (T,) state index per step
    objective_g: float          # fuel + penalties (what the DP minimised)
    reason: np.ndarray          # (T,) reason of the chosen state (rules applied)
    fuel: Fuel = field(default_factory=Fuel)
    elapsed_ms: float = 0.0

    # ----------------------------------------------------------------- per-step views
    def _pick(self, arr) -> np.ndarray:
        return arr[np.arange(self.path.size), self.path]

    @property
    def gear(self) -> np.ndarray:
        return self.table.states.gear[self.path]

    @property
    def converter_mode(self) -> np.ndarray:
        sp = self.table.states
        return np.asarray(sp.converter_modes)[sp.converter_index[self.path]]

    @property
    def fuel_g_per_s(self) -> np.ndarray:
        return self._pick(self.table.fuel_g_per_s)

    @property
    def fuel_g(self) -> float:
        return float(np.sum(self.fuel_g_per_s * self.table.step_s))

    @property
    def distance_m(self) -> float:
        return self.table.distance_m

    @property
    def mpg(self) -> float:
        return mpg(self.distance_m, self.fuel_g, self.fuel)

    @property
    def shifts(self) -> int:
        return int(np.count_nonzero(np.diff(self.gear)))

    @property
    def lockup_events(self) -> int:
        locked = self.converter_mode == "locked"
        return int(np.count_nonzero(locked[1:] & ~locked[:-1]))

    @property
    def infeasible_steps(self) -> np.ndarray:
        """Indices of steps where the chosen state could not meet the trace or broke a rule."""
        return np.flatnonzero(self.reason != OK)

    def infeasible_segments(self) -> list[dict]:
        steps = self.infeasible_steps
        segs: list[dict] = []
        for k in steps:
            if segs and k == segs[-1]["last_step"] + 1 and REASONS[int(self.reason[k])] == segs[-1]["reason"]:
                segs[-1]["last_step"] = int(k)
            else:
                segs.append({"first_step": int(k), "last_step": int(k), "reason": REASONS[int(self.reason[k])]})
        for s in segs:
            s["t_start_s"] = float(self.table.time_s[s["first_step"]])
            s["t_end_s"] = float(self.table.time_s[s["last_step"]])
        return segs

    def time_in_gear(self) -> dict[int, float]:
        dt = self.table.step_s
        return {int(g): round(float(dt[self.gear == g].sum()), 3) for g in range(1, self.table.states.n_gears + 1)}

    @property
    def cylinder_mode(self) -> np.ndarray:
        sp = self.table.states
        return np.asarray(sp.cylinder_modes)[sp.cylinder_index[self.path]]

    def time_in_cylinder_mode(self) -> dict[str, float]:
        dt = self.table.step_s
        return {m: round(float(dt[self.cylinder_mode == m].sum()), 3) for m in self.table.states.cylinder_modes}

    def time_in_converter_mode(self) -> dict[str, float]:
        dt = self.table.step_s
        return {m: round(float(dt[self.converter_mode == m].sum()), 3) for m in self.table.states.converter_modes}

    def clutch_slip_kj(self) -> dict[str, float] | None:
        """Dual-clutch slip energy along the path, kJ: launch (closed-clutch states) and overlap."""
        t = self.table
        if t.clutch_slip_power_w is None:
            return None
        e = self._pick(t.clutch_slip_power_w) * t.step_s / 1e3
        launch = self._pick(t.launch_slip_power_w) * t.step_s / 1e3
        return {"launch": round(float(launch.sum()), 3), "overlap": round(float((e - launch).sum()), 3)}

    def to_dataframe(self) -> pd.DataFrame:
        t = self.table
        import pandas as pd
        return pd.DataFrame({
            "time_s": t.time_s,
            "speed_mph": t.speed_mps / 0.44704,
            "grade": t.grade,
            "state": [t.states.label(int(s)) for s in self.path],
            "gear": self.gear,
            "converter": self.converter_mode,
            "cylinders": self.cylinder_mode,
            "engine_speed_rpm": self._pick(t.engine_speed_rpm),
            "engine_torque_nm": self._pick(t.engine_torque_nm),
            "turbine_speed_rpm": self._pick(t.turbine_speed_rpm),
            "torque_fraction": self._pick(t.torque_fraction),
            "fuel_g_per_s": self.fuel_g_per_s,
            "brake_power_w": self._pick(t.brake_power_w),
            "feasible": self.reason == OK,
            "reason": [REASONS[int(r)] for r in self.reason],
            **({} if t.clutch_slip_power_w is None else
               {"clutch_slip_rpm": self._pick(t.engine_speed_rpm) - self._pick(t.turbine_speed_rpm),
                "clutch_slip_power_w": self._pick(t.clutch_slip_power_w),
                "launch_slip_power_w": self._pick(t.launch_slip_power_w)}),
        })

    def to_csv(self, path) -> None:
        from ..report.output import write_frame_csv
        write_frame_csv(self.to_dataframe(), path)

    def summary(self) -> dict:
        return {
            "vehicle": self.table.vehicle_name,
            "cycle": self.table.cycle_name,
            "mpg": round(self.mpg, 3),
            "fuel_g": round(self.fuel_g, 2),
            "distance_mi": round(self.distance_m / MILE_TO_M, 4),
            "duration_s": round(float(self.table.time_s[-1] - self.table.time_s[0]), 2),
            "shifts": self.shifts,
            "lockup_events": self.lockup_events,
            "status": "ok" if self.infeasible_steps.size == 0 else "infeasible",
            "infeasible_steps": int(self.infeasible_steps.size),
            "steps": int(self.path.size),
            "infeasible_segments": self.infeasible_segments(),
            "time_in_gear": self.time_in_gear(),
            "time_in_converter_mode": self.time_in_converter_mode(),
            "time_in_cylinder_mode": self.time_in_cylinder_mode(),
            **({} if self.table.clutch_slip_power_w is None else {"clutch_slip_kj": self.clutch_slip_kj()}),
            "objective_g": round(self.objective_g, 2),
            "states": self.table.n_states,
            "elapsed_ms": round(self.elapsed_ms, 3),
        }


def solve(table: StateTable, rules: Rules | None = None, fuel: Fuel | None = None) -> Solution:
    """Fuel-optimal state sequence for ``table`` under ``rules`` (section 4.2.4)."""
    t0 = time.perf_counter()
    r = (rules or Rules()).resolved(table)
    graph = compile_graph(table.states, r)
    cost, fuel_g, reason = step_costs(table, r)
    rpm = table.mesau_check_rpm
    objective, path = solve_arrays(cost, fuel_g, rpm, graph, r.beta_grams, r.beta_fraction,
                                   r.mesau_rpm, entry_conditions(table, r, reason))
    chosen = cost[np.arange(path.size), path]
    if np.any(chosen >= HARD_PENALTY_G):
        k = int(np.argmax(chosen >= HARD_PENALTY_G))
        raise InputError(f"the rule set leaves no allowed state at t = {table.time_s[k]:g} s "
                         f"(check --only-gears / --converter against the launch gear and the trace)",
                         field="rules")
    sol = Solution(table, r, path.astype(np.int64), objective, reason[np.arange(path.size), path],
                   fuel or Fuel())
    sol.elapsed_ms = (time.perf_counter() - t0) * 1000.0
    return sol
