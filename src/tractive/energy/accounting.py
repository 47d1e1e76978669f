"""Energy analysis of a measured drive: where the fuel energy went (dissertation ch. 2, Figs. 3-1 to 3-3).

>>> from tractive.energy import analyse, read_measurement
>>> from tractive.vehicle import load_vehicle
>>> res = analyse(load_vehicle("etios-1.5l"), read_measurement("etios-drive1.csv"))  # doctest: +SKIP
>>> res.summary()["subsystems_mj"], res.frame.head()                                 # doctest: +SKIP

Steps: fuel flow (logged, from modal exhaust by eq. 2-29, or by speed density); the
powertrain state of every sample (logged gear, turbine speed and lock-up, else inferred
from rpm/speed); subsystem powers through the vehicle's component models
(:mod:`~tractive.energy.powerflow`); the engine-side split of the fuel energy
(:mod:`~tractive.energy.engine_side`). Every power is the mean over a step (t_(k-1), t_k]
(:mod:`tractive.timestep`: logged speeds linear within it, operating points at the step mean,
kinetic energies exact from both ends) and is integrated over the steps that are not
excluded (gaps), W -> MJ. The frame's rows are steps: its engine speed is the step mean.

Engine and driveline inertia count only while they absorb energy (as in the dissertation,
section 2.2.5); the energy they give back is shown as ``inertia_returned`` (negative) so
that the vehicle-demand items still add up to the brake work. ``net_inertia=True`` reports
the net inertial energy instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..errors import InputError
from ..units import MILE_TO_M
from . import obd
from .combustion import exhaust_fuel_and_efficiency, mpg_from_energy
from .engine_side import engine_balance
from .loads import AccessoryInputs, accessory_torques_nm, inputs_from_measurement
from .measurement import Measurement
from .powerflow import (CLUTCH_SLIP, DECOUPLED, DEMAND_ITEMS, LOCKED, MODE_NAMES, OPEN, RUNNING_RPM, SLIP,
                        DriveState, power_flow)

ENGINE_ITEMS = ("combustion", "thermal", "pumping", "friction")
SUBSYSTEMS = ENGINE_ITEMS + DEMAND_ITEMS


@dataclass
class AnalysisOptions:
    """``net_inertia``: net instead of positive-only inertial energy; ``gear_tolerance``: largest
    |log(measured / gear ratio)| for an inferred gear; ``min_map_kpa``: closed-throttle MAP
    (default: the vehicle's)."""

    net_inertia: bool = False
    gear_tolerance: float = 0.08
    min_map_kpa: float | None = None


@dataclass
class EnergyResult:
    """Per-sample powers and accumulated energies, totals and the summary."""

    vehicle_name: str
    source: str
    frame: pd.DataFrame
    totals_mj: dict[str, float]
    distance_m: float
    duration_s: float
    fuel_g: float
    fuel_source: str
    notes: list[str]
    gaps: list[dict]
    options: AnalysisOptions
    fuel_spec: object
    context: dict = field(default_factory=dict, repr=False)

    @property
    def fuel_mj(self) -> float:
        return self.totals_mj["fuel"]

    @property
    def brake_work_mj(self) -> float:
        return self.totals_mj["brake_work"]

    @property
    def distance_mi(self) -> float:
        return self.distance_m / MILE_TO_M

    @property
    def mpg(self) -> float:
        return mpg_from_energy(self.distance_mi, self.fuel_mj * 1e3, self.fuel_spec)

    def summary(self) -> dict:
        """One JSON-able object: totals, shares (Figs. 3-1, 3-2), residual, notes and gaps."""
        t = self.totals_mj
        fuel = t["fuel"]
        bw = t["brake_work"]
        subs = {k: round(t[k], 6) for k in SUBSYSTEMS}
        share_fuel = {k: _share(t[k], fuel) for k in ENGINE_ITEMS + ("brake_work", "residual") + DEMAND_ITEMS}
        share_demand = {k: _share(t[k], bw) for k in DEMAND_ITEMS}
        return {
            "vehicle": self.vehicle_name, "data": self.source, "samples": int(len(self.frame)),
            "duration_s": round(self.duration_s, 3), "excluded_s": round(sum(g["duration_s"] for g in self.gaps), 3),
            "distance_mi": round(self.distance_mi, 5), "distance_km": round(self.distance_m / 1000, 5),
            "fuel_source": self.fuel_source, "fuel_g": round(self.fuel_g, 3),
            "fuel_l": round(self.fuel_g / 1000 / self.fuel_spec.density_kg_per_l, 5),
            "fuel_mj": round(fuel, 6), "brake_work_mj": round(bw, 6),
            "brake_thermal_efficiency": round(bw / fuel, 6) if fuel > 0 else None,
            "residual_mj": round(t["residual"], 6), "residual_share_of_fuel": _share(t["residual"], fuel),
            "mpg": _round(self.mpg, 4),
            "l_per_100km": _round(self.fuel_g / 1000 / self.fuel_spec.density_kg_per_l / (self.distance_m / 1e5), 4)
            if self.distance_m > 0 else None,
            "subsystems_mj": subs, "share_of_fuel": share_fuel, "share_of_vehicle_demand": share_demand,
            "inertia": "net" if self.options.net_inertia else "positive only (energy returned shown separately)",
            "notes": list(self.notes), "gaps": list(self.gaps),
        }

    def to_csv(self, path) -> None:
        from ..report.output import write_frame_csv
        write_frame_csv(self.frame, path, float_format="%.6g")


def _share(x, total):
    return round(x / total, 6) if total else None


def _round(x, n):
    return None if x is None or not np.isfinite(x) else round(float(x), n)


# ----------------------------------------------------------------------------- fuel
def measured_fuel(m: Measurement, vehicle, fuel):
    """(fuel g/s, eta_c or None, source, notes) from the best fuel source in the measurement."""
    ex = m.settings.exhaust
    eta = None
    notes: list[str] = []
    if all(m.has(q) for q in ("hc", "co", "co2")):
        flow = m.channels.get("exhaust_flow")
        fe, eta, _ = exhaust_fuel_and_efficiency(m.channels["hc"], m.channels["co"], m.channels["co2"],
                                                 flow if flow is not None else np.zeros(m.n), fuel,
                                                 ex.concentrations == "dry", ex.water_gas_k)
        notes.append("combustion efficiency from HC, CO and CO2 (eqs. 2-4 to 2-9)")
        if m.has("fuel"):
            return m.channels["fuel"], eta, "logged fuel flow", notes
        notes.append("fuel flow from modal exhaust by carbon balance (eq. 2-29)")
        return fe, eta, "modal exhaust (eq. 2-29)", notes
    if m.has("fuel"):
        return m.channels["fuel"], None, "logged fuel flow", ["no exhaust species: combustion efficiency taken as 1"]
    f, n2, _ = obd.speed_density_fuel(m, vehicle, fuel)
    return f, None, "speed density", n2 + ["no exhaust species: combustion efficiency taken as 1"]


# ----------------------------------------------------------------------------- state
def drive_state(vehicle, m: Measurement, options: AnalysisOptions) -> tuple[DriveState, list[str]]:
    """Gear, coupling mode and turbine speed of every sample: logged, else inferred."""
    notes: list[str] = []
    v = m.speed_mps
    n_e = m.engine_speed_rpm
    G = vehicle.n_gears
    dt = np.full(m.n, np.inf)
    dt[1:] = np.diff(m.time_s)
    dt[m.segment_start] = np.inf
    if m.has("grade"):
        grade = m.channels["grade"]
    else:
        grade = np.full(m.n, m.settings.constants.grade or 0.0)
        if m.settings.constants.grade is None:
            notes.append("grade not logged: level road assumed")
    overall = obd.overall_ratio_rpm_per_mps(vehicle)
    scale = 1.0
    n_t = m.channels.get("turbine_speed")
    conv = vehicle.converter
    if m.has("gear"):
        g = np.rint(m.channels["gear"]).astype(int)
        bad = np.flatnonzero((g < 0) | (g > G) | (np.abs(m.channels["gear"] - g) > 1e-6))
        if bad.size:
            k = int(bad[0])
            raise InputError(f"gear {m.channels['gear'][k]:g} is not a gear of this vehicle (0 = neutral, "
                             f"1..{G})", **m.where(k, "gear"))
        inferred = False
    else:
        ref = n_t if (n_t is not None and conv is not None) else n_e
        if n_t is None or conv is None:
            scale, share = obd.estimate_speed_scale(v, n_e, overall, vehicle.engine.idle_rpm)
            if share > 0:
                notes.append(f"gear inferred from rpm/speed: the logged rpm/speed clusters sit at {scale:.3f} x the "
                             f"vehicle file's overall ratios ({100 * share:.0f} % of moving samples within 2 %); "
                             + ("a speed signal reading "
                                f"{100 * (1 / scale - 1):+.1f} % or a tire/final-drive mismatch; energies use the "
                                "logged speed (set [constants] speed_scale to correct)" if abs(scale - 1) > 0.02
                                else "consistent with the vehicle file"))
        g, _ = obd.infer_gear(v, ref, overall, scale, options.gear_tolerance)
        inferred = True
    moving = v > 0.0
    mode = np.full(m.n, LOCKED)
    ov = overall * scale
    if conv is not None:
        if m.has("lockup"):
            lk = m.channels["lockup"]
            mode = np.where(lk >= 0.99, LOCKED, np.where(lk <= 0.01, OPEN, SLIP))
        else:
            model_nt = v * ov[np.clip(g - 1, 0, G - 1)]
            nt = n_t if n_t is not None else model_nt
            mode = np.where(np.abs(n_e - nt) <= 0.015 * np.maximum(n_e, 1.0), LOCKED, OPEN)
            notes.append("lock-up not logged: locked where engine and turbine speed agree within 1.5 %")
        mode = np.where(g == 0, DECOUPLED, mode)
    else:
        nt_model = v * ov[np.clip(g - 1, 0, G - 1)]
        slip = moving & (g > 0) & (g <= 2) & (n_e > nt_model * (1 + options.gear_tolerance))
        mode = np.where(slip, CLUTCH_SLIP, np.where(g > 0, LOCKED, DECOUPLED))
        if inferred:
            # no gear matches: the engine turns faster than the input shaft of the lowest gear whose
            # ratio lies below the measured one -> that gear with the clutch slipping (launch, shift
            # engagement, or rpm and speed sampled at different instants); slower than top gear ->
            # clutch open or neutral (coasting)
            ratio = n_e / np.maximum(v, 1e-9)
            below = ratio[:, None] > ov[None, :] * (1 + options.gear_tolerance)
            cand = np.where(below.any(axis=1), np.argmax(below, axis=1) + 1, 0)
            low = moving & (g == 0) & (n_e > RUNNING_RPM) & (cand > 0)
            g = np.where(low, cand, g)
            mode = np.where(low, CLUTCH_SLIP, mode)
    if inferred:
        mv = moving & (n_e > 300)
        if mv.any():
            counts = {MODE_NAMES[k]: round(float(np.mean(mode[mv] == k)), 3) for k in (LOCKED, CLUTCH_SLIP, DECOUPLED)}
            gears = {int(k): round(float(np.mean(g[mv] == k)), 3) for k in range(0, G + 1)}
            share = ", ".join(f"{k} {100 * v:.0f} %" for k, v in counts.items())
            gshare = ", ".join(f"{'no gear' if k == 0 else f'gear {k}'} {100 * v:.0f} %" for k, v in gears.items() if v)
            notes.append(f"inferred states while moving: {share}; time in gear: {gshare}")
    st = DriveState(time_s=m.time_s, dt_s=dt, speed_mps=v, grade=grade, engine_speed_rpm=n_e, gear=g, mode=mode,
                    turbine_speed_rpm=n_t if conv is not None else None)
    return st, notes


# ----------------------------------------------------------------------------- analysis
def evaluate(vehicle, st: DriveState, acc_inputs: AccessoryInputs, fuel_g_per_s, eta_c, m_channels: dict,
             fuel, options: AnalysisOptions, base_vehicle=None):
    """Powers of every subsystem (W) for one set of inputs; used by :func:`analyse` and the scenarios."""
    n_step = st.engine_speed_step_rpm                   # operating point: mean of the step's ends
    running = n_step > 300.0
    acc = accessory_torques_nm(vehicle.accessories, acc_inputs, n_step, running)
    flow = power_flow(vehicle, st, acc, base_vehicle=base_vehicle, min_map_kpa=options.min_map_kpa,
                      net_inertia=options.net_inertia)
    meps = {k: m_channels[k] for k in ("imep", "pmep", "fmep") if k in m_channels}
    eng, extra, notes = engine_balance(vehicle.engine, n_step, flow["_tau_b_nm"], flow["_running"],
                                       fuel_g_per_s, fuel.lhv_mj_per_kg, eta_c, m_channels.get("map"),
                                       m_channels.get("baro"), meps, options.min_map_kpa)
    return flow, eng, extra, notes


def analyse(vehicle, m: Measurement, options: AnalysisOptions | None = None) -> EnergyResult:
    """Energy analysis of measurement ``m`` with ``vehicle`` (see the module docstring)."""
    opt = options or AnalysisOptions()
    fuel = m.settings.fuel
    notes = list(m.notes)
    fuel_g, eta, source, n1 = measured_fuel(m, vehicle, fuel)
    st, n2 = drive_state(vehicle, m, opt)
    acc_in, n3 = inputs_from_measurement(m, vehicle.accessories)
    flow, eng, extra, n4 = evaluate(vehicle, st, acc_in, fuel_g, eta, m.channels, fuel, opt)
    notes += n1 + n2 + n3 + n4 + _model_notes(vehicle)
    w = m.weight_s
    cols = {"time_s": m.time_s, "row": m.row, "weight_s": w, "speed_mps": m.speed_mps, "grade": st.grade,
            "engine_speed_rpm": st.engine_speed_step_rpm, "gear": st.gear,
            "coupling": [MODE_NAMES[int(x)] for x in flow["_mode"]],
            "turbine_speed_rpm": flow["_turbine_speed_rpm"], "brake_torque_nm": flow["_tau_b_nm"],
            "map_kpa": extra["map_kpa"], "fuel_g_per_s": fuel_g, "fuel_map_g_per_s": extra["fuel_map_g_per_s"],
            "eta_c": extra["eta_c"]}
    totals = {}
    names = ("fuel",) + ENGINE_ITEMS + ("brake_work", "residual") + DEMAND_ITEMS
    powers = {**eng, **{k: flow[k] for k in DEMAND_ITEMS}}
    for k in names:
        p = powers[k]
        e = np.cumsum(p * w) / 1e6
        cols[f"{k}_w"] = p
        cols[f"{k}_mj"] = e
        totals[k] = float(e[-1])
    frame = pd.DataFrame(cols)
    demand_sum = sum(totals[k] for k in DEMAND_ITEMS)
    if abs(demand_sum - totals["brake_work"]) > 1e-6 * max(1.0, abs(totals["brake_work"])):
        notes.append(f"vehicle-demand items add to {demand_sum:.4f} MJ against brake work "
                     f"{totals['brake_work']:.4f} MJ")
    if totals["unsourced_drive"] < -1e-3:
        notes.append(f"{-totals['unsourced_drive']:.3f} MJ of driveline demand while no gear or clutch connects "
                     "the engine (unsourced_drive; usually an unlogged downhill grade or speed/rpm sampled at "
                     "different instants)")
    if totals["other_drag"] < 0:
        notes.append("other drag is negative: rolling resistance plus aero exceed the coastdown force")
    dist = float(np.sum(st.mean(m.speed_mps) * w))
    res = EnergyResult(vehicle_name=vehicle.name, source=m.source, frame=frame, totals_mj=totals, distance_m=dist,
                       duration_s=float(np.sum(w)), fuel_g=float(np.sum(fuel_g * w)), fuel_source=source,
                       notes=list(dict.fromkeys(notes)), gaps=list(m.gaps), options=opt, fuel_spec=fuel)
    res.context = {"vehicle": vehicle, "state": st, "acc_inputs": acc_in, "fuel_g_per_s": fuel_g, "eta_c": eta,
                   "channels": m.channels, "weight_s": w, "measurement": m}
    return res


def _model_notes(vehicle) -> list[str]:
    rl = vehicle.roadload
    raw = (vehicle.raw or {}).get("roadload", {})
    out = []
    if rl.cda_m2 <= 0:
        out.append("no cda_m2 in the vehicle file: aero drag is the coastdown C v^2 term")
    if not any(k.startswith("rr_") for k in raw):
        out.append("tire rolling-resistance coefficients (eq. 2-26) are the schema defaults")
    return out
