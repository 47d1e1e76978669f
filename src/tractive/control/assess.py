"""Assess a calibration against the fuel optimum (chapter 5, Table 6-2's production rows).

For each cycle, on one StateTable: the calibration driven by the rule-based controller,
the DP under the same drivability rules (beta, MESAU, enable speeds, deactivation window),
and the fuel-only DP bound (beta = 0, MESAU 0: what the physics alone allows). The gap
is split where it arises: fuel by gear and converter mode, time in each state, the
operating points of both on the BSFC map, and the calibration's shift map with the DP's
shift events drawn over it (Fig. 5-7).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from ..optimize.result import Solution, solve
from ..optimize.rules import PENALISED, Rules, transition
from ..reverse.table import OK, StateTable
from .calibration import Calibration
from .controller import MPS_TO_MPH, ControlResult, run_calibration


def output_rpm_per_mph(vehicle) -> float:
    """Transmission output-shaft rpm per mph of vehicle speed."""
    dl = vehicle.driveline
    tc = dl.transfer_case.ratio if dl.transfer_case is not None else 1.0
    return float(dl.wheels.revs_per_mile / 60.0 * dl.final_drive.ratio * tc)


@dataclass
class Assessment:
    """One calibration on one cycle against the DP and the fuel-only bound."""

    control: ControlResult
    dp: Solution
    bound: Solution

    @property
    def table(self) -> StateTable:
        return self.dp.table

    @property
    def calibration(self) -> Solution:
        return self.control.solution

    def summary(self) -> dict:
        from ..validate import pct_change
        c, d, b = self.calibration, self.dp, self.bound
        ok = c.infeasible_steps.size == 0
        cal_mpg = round(c.mpg, 3) if ok else None
        obj_c, violations = objective_g(c, d.rules)
        return {
            "vehicle": self.table.vehicle_name, "cycle": self.table.cycle_name,
            "calibration": self.control.calibration.name,
            "status": "ok" if ok and d.infeasible_steps.size == 0 else "infeasible",
            "calibration_mpg": cal_mpg, "dp_mpg": round(d.mpg, 3), "bound_mpg": round(b.mpg, 3),
            "gap_pct": pct_change(c.mpg, d.mpg) if ok else None,          # None too on a trace that never moves
            "bound_gap_pct": pct_change(c.mpg, b.mpg) if ok else None,
            "calibration_fuel_g": round(c.fuel_g, 2), "dp_fuel_g": round(d.fuel_g, 2), "bound_fuel_g": round(b.fuel_g, 2),
            "calibration_objective_g": round(obj_c, 2), "dp_objective_g": round(d.objective_g, 2),
            "shifts": c.shifts, "dp_shifts": d.shifts, "bound_shifts": b.shifts,
            "lockup_events": c.lockup_events, "dp_lockup_events": d.lockup_events,
            "fallbacks": self.control.n_fallbacks, "fallbacks_by_kind": dict(self.control.fallbacks),
            "rule_violations": violations,
            "infeasible_steps": int(c.infeasible_steps.size), "dp_infeasible_steps": int(d.infeasible_steps.size),
            "fuel_by_state_g": {"calibration": fuel_by_state(c), "dp": fuel_by_state(d)},
            "time_in_gear_s": {"calibration": c.time_in_gear(), "dp": d.time_in_gear()},
            "time_in_converter_mode_s": {"calibration": c.time_in_converter_mode(), "dp": d.time_in_converter_mode()},
            "time_in_cylinder_mode_s": {"calibration": c.time_in_cylinder_mode(), "dp": d.time_in_cylinder_mode()},
        }


def assess(table: StateTable, calibration: Calibration, rules: Rules, vehicle=None) -> Assessment:
    """Calibration, DP (same rules) and fuel-only bound on one StateTable."""
    cal = calibration.bound(output_rpm_per_mph(vehicle) if vehicle is not None else None)
    dp = solve(table, rules)
    bound = solve(table, replace(rules, beta_percent=0.0, beta_constant=None, mesau_rpm=0.0))
    ctl = run_calibration(table, cal, dp.rules)
    return Assessment(ctl, dp, bound)


def fuel_by_state(sol: Solution) -> dict[str, float]:
    """Fuel (g) by gear and converter mode ("3 locked", "2 open", ...; cylinder modes summed), labelled
    like the state labels of every other command."""
    sp = sol.table.states
    fuel = sol.fuel_g_per_s * sol.table.step_s
    out: dict[str, float] = {}
    for g in range(1, sp.n_gears + 1):
        for m in sp.converter_modes:
            sel = (sol.gear == g) & (sol.converter_mode == m)
            out[f"{g} {_short(m)}"] = round(float(fuel[sel].sum()), 2)
    return out


def _short(mode: str) -> str:
    return mode                 # one vocabulary: open, slip, locked (as StateSpace.label)


def objective_g(sol: Solution, rules: Rules) -> tuple[float, int]:
    """What the DP minimises (fuel + beta penalties, eqs. 4-28/4-29), evaluated along ``sol``'s
    path; transitions the rules forbid are counted (and penalised like a shift)."""
    t = sol.table
    fuel_g = t.fuel_g_per_s * t.step_s[:, None]
    path = sol.path
    total = float(fuel_g[np.arange(path.size), path].sum())
    total += rules.infeasible_penalty_g * int(np.count_nonzero(sol.reason != OK))
    violations = 0
    for k in np.flatnonzero(np.diff(path)) + 1:
        a, b = int(path[k - 1]), int(path[k])
        f = transition(t.states, a, b, rules)
        if f is None:
            violations += 1
            f = PENALISED
        if f & PENALISED:
            total += rules.beta_grams + rules.beta_fraction * float(fuel_g[k - 1, a])
    return total, violations


def dp_shift_events(a: Assessment) -> pd.DataFrame:
    """The DP's shifts with the pedal the calibration would read for that gear pair."""
    t, path = a.table, a.dp.path
    cal = a.control.calibration
    sp = t.states
    gear = a.dp.gear
    modes = sp.converter_modes
    rows = []
    for k in range(1, path.size):
        if gear[k] == gear[k - 1]:
            continue
        lower = int(min(gear[k], gear[k - 1]))
        f = float(np.nan_to_num(t.torque_fraction[k - 1, sp.index(lower, modes[0], sp.cylinder_modes[0])], nan=1.0))
        rows.append({"time_s": float(t.time_s[k]), "from_gear": int(gear[k - 1]), "to_gear": int(gear[k]),
                     "speed_mph": float(t.speed_mps[k] * MPS_TO_MPH), "pedal_pct": cal.pedal_from_fraction(f)})
    return pd.DataFrame(rows, columns=["time_s", "from_gear", "to_gear", "speed_mph", "pedal_pct"])


def step_frame(a: Assessment) -> pd.DataFrame:
    """Per-step comparison: both state sequences and their fuel."""
    c, d = a.calibration.to_dataframe(), a.dp.to_dataframe()
    return pd.DataFrame({"time_s": c.time_s, "speed_mph": c.speed_mph, "pedal_pct": a.control.pedal_pct,
                         "calibration_state": c.state, "dp_state": d.state,
                         "calibration_fuel_g_per_s": c.fuel_g_per_s, "dp_fuel_g_per_s": d.fuel_g_per_s,
                         "calibration_engine_speed_rpm": c.engine_speed_rpm, "dp_engine_speed_rpm": d.engine_speed_rpm,
                         "calibration_engine_torque_nm": c.engine_torque_nm, "dp_engine_torque_nm": d.engine_torque_nm,
                         "calibration_reason": c.reason})


# ----------------------------------------------------------------------------- report
def report_files(cycle: str) -> list[str]:
    return [f"{cycle}_{n}" for n in ("fuel_by_state.png", "time_in_state.png", "operating_points.png",
                                     "shift_map.png", "steps.csv")]


def write_report(a: Assessment, engine, directory) -> list[str]:
    """Plots and a per-step CSV for one cycle; returns the file names."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..report.output import save_figure
    cyc = a.table.cycle_name
    files = report_files(cyc)
    s = a.summary()
    title = (f"{a.table.vehicle_name} on {cyc}: calibration {a.calibration.mpg:.2f} mpg, DP {a.dp.mpg:.2f} mpg, "
             f"bound {a.bound.mpg:.2f} mpg")

    # fuel by gear and converter mode
    fc, fd = s["fuel_by_state_g"]["calibration"], s["fuel_by_state_g"]["dp"]
    keys = [k for k in fc if fc[k] > 0 or fd[k] > 0]
    x = np.arange(len(keys))
    fig, ax = plt.subplots(figsize=(10, 5))
    ax.bar(x - 0.2, [fc[k] for k in keys], 0.4, label=f"calibration ({a.calibration.fuel_g:.0f} g)")
    ax.bar(x + 0.2, [fd[k] for k in keys], 0.4, label=f"DP ({a.dp.fuel_g:.0f} g)")
    ax.set_xticks(x, keys)
    ax.set_ylabel("fuel (g)")
    ax.set_title(title, fontsize=9)
    ax.legend()
    save_figure(fig, directory / files[0], (ax,))

    # time in states side by side
    groups = [("gear", {str(k): v for k, v in s["time_in_gear_s"]["calibration"].items()},
               {str(k): v for k, v in s["time_in_gear_s"]["dp"].items()}),
              ("converter", s["time_in_converter_mode_s"]["calibration"], s["time_in_converter_mode_s"]["dp"])]
    if a.table.states.cylinder_modes[1:]:
        groups.append(("cylinders", s["time_in_cylinder_mode_s"]["calibration"], s["time_in_cylinder_mode_s"]["dp"]))
    fig, axes = plt.subplots(1, len(groups), figsize=(4 * len(groups) + 2, 4.5))
    for ax, (name, tc, td) in zip(np.atleast_1d(axes), groups):
        ks = list(tc)
        xx = np.arange(len(ks))
        ax.bar(xx - 0.2, [tc[k] for k in ks], 0.4, label="calibration")
        ax.bar(xx + 0.2, [td[k] for k in ks], 0.4, label="DP")
        ax.set_xticks(xx, ks)
        ax.set_title(f"time in {name} (s)")
    np.atleast_1d(axes)[0].legend()
    fig.suptitle(title, fontsize=9)
    save_figure(fig, directory / files[1], tuple(np.atleast_1d(axes)))

    # operating points on the BSFC map
    sp = np.linspace(engine.idle_rpm, engine.max_rpm, 120)
    tq_max = engine.max_torque_nm(sp)
    tq = np.linspace(0.0, tq_max.max(), 100)
    S, Tq = np.meshgrid(sp, tq)
    bsfc = np.where(Tq <= engine.max_torque_nm(S), engine.bsfc_g_per_kwh(S, Tq), np.nan)
    fig, ax = plt.subplots(figsize=(9, 6))
    levels = np.unique(np.clip(np.nanpercentile(bsfc, [1, 5, 10, 20, 35, 50, 70, 90]), 150, 2000).round(0))
    cs = ax.contour(S, Tq, bsfc, levels=levels, colors="grey", linewidths=0.8)
    ax.clabel(cs, fmt="%.0f", fontsize=8)
    ax.plot(sp, tq_max, "k", lw=1.5, label="full load")
    moving = ~a.table.standstill
    for sol, mk, lab in ((a.calibration, "o", "calibration"), (a.dp, "x", "DP")):
        df = sol.to_dataframe()
        ax.scatter(df.engine_speed_rpm[moving], df.engine_torque_nm[moving], s=8, marker=mk, alpha=0.5, label=lab)
    ax.set_xlabel("engine speed (rpm)")
    ax.set_ylabel("engine torque (N m)")
    ax.set_title(f"operating points on the BSFC map (g/kWh): {title}", fontsize=9)
    ax.legend()
    save_figure(fig, directory / files[2], (ax,))

    # shift map with the DP's shift events (Fig. 5-7)
    cal = a.control.calibration
    ev = dp_shift_events(a)
    fig, ax = plt.subplots(figsize=(10, 6))
    cmap = plt.get_cmap("viridis", cal.n_gears)
    for g in range(1, cal.n_gears):
        ax.plot(cal.upshift[g - 1], cal.shift_pedal_pct, "-", color=cmap(g - 1), lw=2, label=f"{g}-{g + 1} up")
        ax.plot(cal.downshift[g - 1], cal.shift_pedal_pct, "--", color=cmap(g - 1), lw=1)
        up = ev[(ev.from_gear == g) & (ev.to_gear > g)]
        dn = ev[(ev.to_gear == g) & (ev.from_gear > g)]
        ax.scatter(up.speed_mph, up.pedal_pct, marker="^", color=cmap(g - 1), s=30, edgecolor="k", lw=0.5)
        ax.scatter(dn.speed_mph, dn.pedal_pct, marker="v", color=cmap(g - 1), s=30, edgecolor="k", lw=0.5)
    ax.set_xlim(0, max(10.0, float(a.table.speed_mps.max() * MPS_TO_MPH) * 1.3))
    ax.set_xlabel("vehicle speed (mph)")
    ax.set_ylabel("pedal (%)")
    ax.set_title(f"calibration shift map (solid up, dashed down) and the DP's shifts (triangles): {cyc}", fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    save_figure(fig, directory / files[3], (ax,))

    from ..report.output import write_frame_csv
    write_frame_csv(step_frame(a), directory / files[4])
    return files
