"""Reverse tractive road-load demand model (dissertation section 4.2.2, eqs. 4-1 to 4-19).

From a speed/grade trace, compute backwards - wheel, axle, final drive, driveshaft,
transfer case, every gear, every converter mode - what the engine would have to do in
*every* powertrain state at every time step, vectorised over time x state.

Time steps (the convention of :mod:`tractive.timestep`, refining eq. 4-1)
--------------------------------------------------------------------------
Row k of the table is the step (t_{k-1}, t_k], over which the trace is linear. The
dissertation differentiates backwards, a_k = (V_k - V_{k-1}) / dt (eq. 4-1), and then
takes force and power at the end speed V_k; every 1 s step then gains a spurious
1/2 m dV^2 of kinetic energy (+4 to +5 % positive wheel work on UDDS, first-order in the
step). Here the backward difference is kept, but:

* the wheel force is power-equivalent at the step-mean speed V_bar: road load and grade
  integrated exactly over the linear trace, plus m a_k, whose power m a_k V_bar is the exact
  1/2 m (V_k^2 - V_{k-1}^2) / dt (:meth:`RoadLoad.step_force_n`);
* every shaft (wheels, axle, driveshaft, transfer case, gearbox, turbine) runs at its
  step-mean speed omega_bar with the step's acceleration alpha; J alpha omega_bar is the exact
  1/2 J (omega_k^2 - omega_{k-1}^2) / dt, so torque x speed stage by stage is the step's mean
  power;
* each state's engine speed is one function of (turbine speed, step torque) - the coupling:
  locked, converter slip, open converter (K-factor with idle and closed-throttle limits), DCT
  launch clutch. The **operating point** (fuel, limits, accessories) is that function at the
  step-mean turbine speed; the **engine and impeller inertia** term takes alpha from the same
  function at the step's two ends, ``engine_speed_end_rpm`` (exact kinetic energy for every
  kinematic coupling). As in the dissertation, the previous end is the same state's: the
  table assumes the state was held through the step;
* a step is at **standstill** when the vehicle is at rest at both its ends; then the engine
  idles in every state. A launch step (rest -> moving) and a stopping step (moving -> rest) are
  moving steps whose end at rest has the engine at idle;
* row 0 is the initial condition: no acceleration and no time (``StateTable.step_s`` weight 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..timestep import step_end, step_mean, step_rate, step_start
from ..units import RADPS_TO_RPM, RPM_TO_RADPS
from ..vehicle.vehicle import Vehicle
from .states import CONVERTER_MODES, StateSpace
from .coupling import finish
from .table import ABOVE_FULL_LOAD, ABOVE_MAX_SPEED, BELOW_IDLE, OK, StateTable, hardware_fields


@dataclass(frozen=True)
class DemandOptions:
    """Physics options of the reverse model.

    ``min_map_kpa``: closed-throttle MAP that sets the engine-braking torque (section
    4.3.1.3); None uses the vehicle's value. ``decel_fuel_cutoff``: zero fuel while at
    closed throttle above ``dfco_min_rpm`` (off by default, as in the dissertation).
    ``cylinder_modes``: None (2 when the vehicle has cylinder-deactivation hardware, else 1),
    or 1 / 2 explicitly; 2 without the hardware is an inert dimension (same physics), used
    by the 48-state benchmark. ``idle_in_drive``: share of
    the stalled converter's drag (N_idle / K(0))^2 (eq. 2-23) the engine carries at a stop
    in Drive; 0 (the default, as the dissertation) idles with the accessory load only,
    1 is a full stall load, values between model neutral-idle control.
    ``engine_braking_feedback``: False is Table 4-7's first row - the engine is assumed to
    absorb whatever negative torque the trace asks for (no closed-throttle limit on the
    converter or the brakes; fuel at closed throttle), as before section 4.3.1.3.
    """

    min_map_kpa: float | None = None
    decel_fuel_cutoff: bool = False
    dfco_min_rpm: float = 1000.0
    cylinder_modes: int | None = None
    idle_in_drive: float = 0.0
    engine_braking_feedback: bool = True


def state_space_for(vehicle: Vehicle, cylinder_modes: int | None = None) -> StateSpace:
    if cylinder_modes is None:
        cylinder_modes = 2 if vehicle.deactivation is not None else 1
    if vehicle.converter is not None:
        conv = CONVERTER_MODES
    else:   # a dual clutch has a clutch-slip (shift overlap) state besides the closed clutch
        conv = ("slip", "locked") if getattr(vehicle, "clutch", None) is not None else ("locked",)
    cyl = ("all", "deactivated")[:cylinder_modes]
    return StateSpace(vehicle.n_gears, conv, cyl)


class WheelDemand(NamedTuple):
    """What the wheels need over each step (arrays of shape (T,))."""

    force_n: np.ndarray          # power-equivalent tractive force at the step-mean speed (eq. 2-25)
    speed_radps: np.ndarray      # step-mean wheel speed (eq. 4-5)
    accel_radps2: np.ndarray     # wheel acceleration over the step (eq. 4-1)
    torque_nm: np.ndarray        # wheel torque (eq. 4-4)
    power_w: np.ndarray          # step-mean wheel power (eq. 4-3), exact for the linear trace
    mean_speed_mps: np.ndarray   # step-mean vehicle speed
    standstill: np.ndarray       # at rest at both ends of the step


def wheel_demand(vehicle: Vehicle, cycle) -> WheelDemand:
    """Tractive force, wheel speed, acceleration, torque and power of every step (eqs. 2-25, 4-1 to 4-5)."""
    v1 = cycle.speed_mps
    v0 = step_start(v1)
    a = step_rate(v1, cycle.dt_s)                                         # eq. 4-1
    force = vehicle.roadload.step_force_n(v0, v1, a, step_start(cycle.grade), cycle.grade)
    v_bar = step_mean(v1)
    r = vehicle.driveline.wheels.radius_m
    return WheelDemand(force, v_bar / r, a / r, force * r, force * v_bar, v_bar, (v0 <= 0.0) & (v1 <= 0.0))


def demand(vehicle: Vehicle, cycle, options: DemandOptions | None = None) -> StateTable:
    """Compute the :class:`StateTable` of ``vehicle`` over ``cycle`` (steps as in the module docstring),
    by the fused compiled kernel of :mod:`.fused`; :func:`demand_vectorised` is the same model in
    numpy, its test oracle."""
    from .fused import demand_fused
    return demand_fused(vehicle, cycle, options)


def demand_vectorised(vehicle: Vehicle, cycle, options: DemandOptions | None = None) -> StateTable:
    """The reference reverse model, vectorised over (time, state) in numpy."""
    opt = options or DemandOptions()
    eng = vehicle.engine
    conv = vehicle.converter
    space = state_space_for(vehicle, opt.cylinder_modes)
    dt = cycle.dt_s
    min_map = eng.default_min_map_kpa if opt.min_map_kpa is None else float(opt.min_map_kpa)

    wd = wheel_demand(vehicle, cycle)
    tau_o, w_o, a_o = vehicle.driveline.transmission_output(wd.torque_nm, wd.speed_radps, wd.accel_radps2)
    tau_t, w_t, a_t = vehicle.gearbox.input(tau_o, w_o, a_o)             # (T, G), step means
    if conv is not None:
        tau_t = tau_t + conv.turbine_inertia_kg_m2 * a_t
    n_t = w_t * RADPS_TO_RPM                                              # step-mean turbine speed
    n_t_end = step_end(w_t, a_t, dt) * RADPS_TO_RPM                       # at t_k
    standstill = wd.standstill
    moving = ~standstill[:, None]                                         # the step
    moving_end = (cycle.speed_mps > 0.0)[:, None]                         # the instant t_k
    i_eng = vehicle.engine_side_inertia_kg_m2

    idle = eng.idle_rpm
    acc_fn = vehicle.accessories.torque_nm
    gear_no = np.arange(1, space.n_gears + 1)[None, :]
    n_e_blocks, end_blocks, t_imp_blocks, brake_blocks = [], [], [], []
    for mode in space.converter_modes:
        brake = np.zeros_like(n_t)
        if mode == "open":
            # the same coupling function at the step's end (for the inertia) and at its mean
            n_end, _, _ = _open_converter(conv, eng, acc_fn, n_t_end, tau_t, dt, idle, i_eng, min_map, moving_end,
                                          feedback=opt.engine_braking_feedback)
            n_end = np.where(moving_end, n_end, idle)
            alpha = step_rate(n_end * RPM_TO_RADPS, dt)
            n_e, t_imp, brake = _open_converter(conv, eng, acc_fn, n_t, tau_t, dt, idle, i_eng, min_map, moving,
                                                alpha_radps2=alpha, feedback=opt.engine_braking_feedback)
        else:
            n_e = _coupled_engine_speed_rpm(mode, conv, n_t, tau_t, idle, gear_no, moving)
            n_end = _coupled_engine_speed_rpm(mode, conv, n_t_end, tau_t, idle, gear_no, moving_end)
            t_imp = tau_t
        n_e_blocks.append(np.where(moving, n_e, idle))
        end_blocks.append(np.where(moving_end, n_end, idle))
        t_imp_blocks.append(t_imp)
        brake_blocks.append(brake)
    n_e = np.concatenate(n_e_blocks, axis=1)
    n_end = np.concatenate(end_blocks, axis=1)
    t_imp = np.concatenate(t_imp_blocks, axis=1)
    brake = np.concatenate(brake_blocks, axis=1)
    n_tt = np.tile(n_t, (1, len(space.converter_modes)))
    t_tt = np.tile(tau_t, (1, len(space.converter_modes)))
    is_open = np.repeat(np.asarray(space.converter_modes) == "open", space.n_gears)[None, :]

    # engine (+ impeller, flexplate, accessories) inertia from the ends of the step: with the
    # engine at the step-mean speed its power is the exact kinetic-energy change
    alpha_e = step_rate(n_end * RPM_TO_RADPS, dt)
    tau_req = t_imp + i_eng * alpha_e + acc_fn(n_e)            # eq. 2-21 (inverted)

    engines = [eng]
    if space.cylinder_modes[1:]:
        engines.append(vehicle.deactivated_engine or eng)     # inert dimension without the hardware
    blocks = [_engine_side(e, n_e, tau_req, brake, is_open, moving, standstill, idle, min_map, opt, conv,
                           vehicle) for e in engines]
    fuel, tau_eng, tau_req_all, brake_all, reason, frac, tau_max = (
        np.concatenate([b[i] for b in blocks], axis=1) for i in range(7))
    n_cyl = len(engines)
    n_e_all = np.tile(n_e, (1, n_cyl))
    n_end_all = np.tile(n_end, (1, n_cyl))
    n_tt, t_tt = np.tile(n_tt, (1, n_cyl)), np.tile(t_tt, (1, n_cyl))
    window_ok = np.ones(n_e_all.shape, dtype=bool)    # set by coupling.deactivation_window
    n_e, tau_req, brake = n_e_all, tau_req_all, brake_all

    table = StateTable(
        cycle_name=cycle.name, states=space, time_s=cycle.time_s, dt_s=dt, speed_mps=cycle.speed_mps,
        grade=cycle.grade, wheel_force_n=wd.force_n, wheel_power_w=wd.power_w, standstill=standstill,
        fuel_g_per_s=fuel, engine_speed_rpm=n_e, engine_torque_nm=tau_eng, required_torque_nm=tau_req,
        turbine_speed_rpm=n_tt, turbine_torque_nm=t_tt, torque_fraction=frac, brake_power_w=brake,
        reason=reason, full_load_torque_nm=tau_max, min_map_kpa=min_map, cylinder_window_ok=window_ok,
        mean_speed_mps=wd.mean_speed_mps, **hardware_fields(vehicle), engine_speed_end_rpm=n_end_all)
    return finish(table, vehicle, opt)       # DCT clutch slip, deactivation slip and window


def _coupled_engine_speed_rpm(mode, conv, n_t, tau_t, idle, gear_no, moving):
    """Engine speed of a kinematic coupling at turbine speed ``n_t`` (rpm), each (T, G).

    * locked converter (or a closed clutch): the turbine's speed;
    * converter clutch slip: turbine speed plus the controlled slip, in the torque's direction;
    * no converter (DCT, manual): the launch clutch slips below idle in the lowest two gears
      (section 7.4.2.1); the engine holds idle and the clutch carries the turbine torque 1:1.
      A dual clutch's launch and overlap slip are applied afterwards
      (:func:`tractive.reverse.coupling.apply_dual_clutch`).
    """
    if mode == "slip" and conv is not None:
        sign = np.where(tau_t >= 0, 1.0, -1.0)
        return np.maximum(n_t + sign * conv.slip_speed_rpm(n_t), 0.0)
    if conv is None:
        launch = moving & (n_t < idle) & (gear_no <= 2)
        return np.where(launch, idle, n_t)
    return n_t


def _open_converter(conv, eng, acc_fn, n_t, tau_t, dt, idle, i_eng, min_map, moving, alpha_radps2=None,
                    feedback=True):
    """Open converter, reverse direction, with the engine's idle and closed-throttle limits.

    Returns (engine speed, impeller torque, brake power), each (T, G). ``alpha_radps2`` is the
    engine's acceleration over the step; None takes it from this call's own engine speeds
    (which is how the end-of-step speeds are found).

    * Below idle the idle governor holds idle and the converter creeps: the impeller
      absorbs (N_idle / K(SR))^2 at SR = N_t / N_idle and the friction brakes take the
      turbine torque the trace does not need.
    * When the engine would have to brake harder than its closed-throttle torque, it sits
      at closed throttle and the converter moves toward coupling; engine speed is found
      by eight fixed-point passes (:func:`_closed_throttle_step`), or where they settle in a
      2-cycle by a root search between its two speeds (:func:`_closed_throttle_root`), and
      the brakes take the rest (section 4.3.1.3).
    """
    n_e, t_imp, _ = conv.invert_open(n_t, tau_t)
    brake = np.zeros_like(n_t)
    n_e = n_e.copy()
    t_imp = t_imp.copy()
    creep = moving & (n_e < idle)
    if creep.any():
        n_e[creep] = idle
        t_imp[creep], brake[creep] = _converter_at_engine_speed(conv, n_t[creep], tau_t[creep], idle)
    if alpha_radps2 is None:
        alpha_e = step_rate(np.where(moving, n_e, idle) * RPM_TO_RADPS, dt)
    else:
        alpha_e = alpha_radps2
    tau_req = t_imp + i_eng * alpha_e + acc_fn(n_e)
    clamp = moving & ~creep & (tau_req < eng.closed_throttle_torque_nm(n_e, min_map)) & feedback
    if clamp.any():
        nt_c, tt_c, al_c = n_t[clamp], tau_t[clamp], alpha_e[clamp]
        passes = [n_e[clamp]]
        for _ in range(8):
            passes.append(_closed_throttle_step(conv, eng, acc_fn, passes[-1], nt_c, tt_c, al_c, idle, i_eng, min_map))
        n_o = _closed_throttle_root(conv, eng, acc_fn, *passes[-3:], nt_c, tt_c, al_c, idle, i_eng, min_map)
        # the converter relation is the final word: impeller torque from (N_e / K(SR))^2
        n_e[clamp] = n_o
        t_imp[clamp], brake[clamp] = _converter_at_engine_speed(conv, nt_c, tt_c, n_o)
    return n_e, t_imp, brake


def _closed_throttle_step(conv, eng, acc_fn, n_o, n_t, tau_t, alpha, idle, i_eng, min_map):
    """One pass of the closed-throttle fixed point: the engine speed at which the open converter
    at turbine speed ``n_t`` passes the turbine torque that the engine at closed throttle absorbs
    at ``n_o`` (its closed-throttle torque less accessories and inertia, through the torque
    ratio), or the trace's own turbine torque ``tau_t`` when that is less negative."""
    t_avail = eng.closed_throttle_torque_nm(n_o, min_map) - acc_fn(n_o) - i_eng * alpha
    sr_guess = n_t / np.maximum(n_o, 1.0)
    t_t_eff = np.maximum(tau_t, conv.torque_ratio_at(sr_guess) * t_avail)
    n_new, _, _ = conv.invert_open(n_t, t_t_eff)
    return np.maximum(n_new, idle)


def _closed_throttle_root(conv, eng, acc_fn, n6, n7, n8, n_t, tau_t, alpha, idle, i_eng, min_map,
                          iterations: int = 60, tol: float = 1e-12):
    """The closed-throttle fixed point where eight plain passes have not found it.

    ``n6``, ``n7``, ``n8`` are the last three passes (each g of the one before, g:
    :func:`_closed_throttle_step`). Mostly the passes have converged, or converge
    monotonically; then ``n8`` is kept, as before. Where g's slope exceeds one, or g jumps,
    they settle in a 2-cycle instead: the last steps alternate in sign, so h(n) = g(n) - n
    changes sign between ``n6`` and ``n7``. g jumps where the engine's closed-throttle torque
    less its accessories changes sign: the converter's inversion then goes from its drive to
    its overrun branch (the pickup at 3,291 rpm: 9 of its 6,850 open state-steps on UDDS, gears
    1-2 in overrun, the 2-cycle's speeds 4 % apart; eight passes had ended on either, by
    parity). The speed is then found where h changes sign, a root or the jump, by the Illinois
    method (a regula falsi that halves the kept end's residual when the same end is kept
    twice): to a residual of ``tol`` of the engine speed, or after ``iterations`` steps at the
    jump. The compiled kernel decides as this does, but on its passes before convergence."""
    def g(n, sel):
        return _closed_throttle_step(conv, eng, acc_fn, n, n_t[sel], tau_t[sel], alpha[sel], idle, i_eng, min_map)

    out = n8.copy()
    h_a, h_b = n7 - n6, n8 - n7
    converged = np.abs(n8 - n7) <= 1e-13 * n7
    sel = np.flatnonzero((h_a * h_b < 0.0) & ~converged)
    if sel.size == 0:
        return out
    a, b, h_a, h_b = n6[sel], n7[sel], h_a[sel], h_b[sel]
    x = b.copy()
    side = np.zeros(sel.size, np.int8)
    live = np.ones(sel.size, bool)
    for _ in range(iterations):
        x = np.where(live, (a * h_b - b * h_a) / (h_b - h_a), x)
        h_x = g(x, sel) - x
        live &= ~(np.abs(h_x) <= tol * x)
        if not live.any():
            break
        keep_a = live & (h_x * h_b > 0.0)          # x replaces b: a is kept
        keep_b = live & ~keep_a
        h_a = np.where(keep_a & (side == -1), 0.5 * h_a, h_a)
        h_b = np.where(keep_b & (side == 1), 0.5 * h_b, h_b)
        b, h_b = np.where(keep_a, x, b), np.where(keep_a, h_x, h_b)
        a, h_a = np.where(keep_b, x, a), np.where(keep_b, h_x, h_a)
        side = np.where(keep_a, -1, np.where(keep_b, 1, side)).astype(np.int8)
    out[sel] = x
    return out


def _converter_at_engine_speed(conv, n_t, t_t_required, n_e):
    """Impeller torque at a given engine speed, and the brake power for any surplus.

    With engine speed fixed (idle governor, or closed throttle), SR = N_t / N_e sets the
    impeller torque (N_e / K(SR))^2 (negative in overrun, eq. 2-23) and the turbine torque
    TR(SR) times it; whatever the trace does not need goes to the friction brakes.
    """
    sr = np.clip(n_t / np.maximum(n_e, 1.0), 0.0, conv.speed_ratio[-1])
    sign = np.where(sr > 1.0, -1.0, 1.0)
    t_imp = sign * (n_e / conv.k_factor(sr)) ** 2
    t_t_delivered = conv.torque_ratio_at(sr) * t_imp
    brake = np.maximum(t_t_delivered - t_t_required, 0.0) * n_t * RPM_TO_RADPS
    return t_imp, brake


def _engine_side(eng, n_e, tau_req, brake, is_open, moving, standstill, idle, min_map, opt, conv, vehicle):
    """Engine limits, fuel and feasibility for one engine configuration (eqs. 4-18, 4-19).

    Returns (fuel, engine torque, required torque, brake power, reason, torque fraction,
    full-load torque), each (T, G x converter modes).
    """
    tau_ct = eng.closed_throttle_torque_nm(n_e, min_map)
    closed = tau_req < tau_ct
    if opt.engine_braking_feedback:
        brake = np.where(closed & moving, brake + (tau_ct - tau_req) * n_e * RPM_TO_RADPS, brake)
    tau_eng = np.maximum(tau_req, tau_ct)      # without feedback: fuel at closed throttle, no brake surplus
    tau_max = eng.max_torque_nm(n_e)
    reason = np.zeros(n_e.shape, dtype=np.int8)
    reason[(tau_req > tau_max)] = ABOVE_FULL_LOAD
    reason[n_e > eng.max_rpm] = ABOVE_MAX_SPEED
    reason[(~is_open) & (n_e < idle - 1e-9)] = BELOW_IDLE
    fuel = eng.fuel_g_per_s(n_e, tau_eng)
    if opt.decel_fuel_cutoff:
        fuel = np.where(closed & moving & (n_e >= opt.dfco_min_rpm), 0.0, fuel)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = (tau_req - tau_ct) / (tau_max - tau_ct)
    tau_req = tau_req.copy()
    if standstill.any():      # the engine idles in every state (section 4.4)
        st = standstill[:, None] & np.ones_like(n_e, dtype=bool)
        one = np.array([idle])
        acc_idle = float(vehicle.accessories.torque_nm(one)[0])
        if conv is not None and opt.idle_in_drive > 0:
            stall_drag = float((idle / conv.k_factor(np.array([0.0]))[0]) ** 2)
            acc_idle = min(acc_idle + opt.idle_in_drive * stall_drag, float(eng.max_torque_nm(one)[0]))
        fuel = np.where(st, float(eng.fuel_g_per_s(one, np.array([acc_idle]))[0]), fuel)
        tau_eng = np.where(st, acc_idle, tau_eng)
        tau_req = np.where(st, acc_idle, tau_req)
        reason = np.where(st, OK, reason).astype(np.int8)
        brake = np.where(st, 0.0, brake)
        tau_max = np.where(st, float(eng.max_torque_nm(one)[0]), tau_max)
        ct_idle = float(eng.closed_throttle_torque_nm(one, min_map)[0])
        frac = np.where(st, (acc_idle - ct_idle) / (tau_max - ct_idle), frac)
    return fuel, tau_eng, tau_req, brake, reason, frac, tau_max
