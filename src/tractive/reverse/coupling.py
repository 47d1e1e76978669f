"""Steps applied to a StateTable after the core reverse model: clutch slip and the deactivation window.

The core (:func:`tractive.reverse.demand.demand`, or a compiled kernel that reproduces it)
fills every state's columns with a converter or a closed clutch. The physics here then
rewrites the columns whose engine speed a slipping clutch sets, with the same step
convention (:mod:`tractive.timestep`): operating point at the step mean, the engine-inertia
term from the step's two ends.

* :func:`apply_dual_clutch` - DCT launch slip in the launch gear(s), the shift-overlap slip
  state ("slip" converter mode of a DCT), clutch drag (section 7.4.2, :mod:`..vehicle.clutch`);
  MESAU is checked on the clutch's input speed, not on the slipping engine's;
* :func:`apply_deactivation_slip` - the converter slip that deactivated operation must run
  with (NVH; Fig. 7-20), in the deactivated block only;
* :func:`deactivation_window` - the hardware window and the no-fly zones in engine speed x
  torque (section 6.3, Fig. 6-1) for the deactivated states.

:func:`finish` runs the three in that order; ``demand`` calls it.
"""

from __future__ import annotations

import numpy as np

from ..timestep import step_rate
from ..units import RPM_TO_RADPS
from .table import StateTable


def _input_end_rpm(table: StateTable) -> np.ndarray:
    """Gearbox input (turbine) speed at t_k from its step mean: in a gear it follows the vehicle."""
    v_bar = table.mean_speed_mps[:, None]
    v1 = np.asarray(table.speed_mps, float)[:, None]
    return np.where(v_bar > 0, table.turbine_speed_rpm * v1 / np.where(v_bar > 0, v_bar, 1.0), 0.0)


def recompute_columns(table: StateTable, vehicle, cols, engine_rpm, engine_end_rpm, clutch_torque_nm, opt,
                      brake_w=None) -> None:
    """Rewrite the engine side of state columns ``cols`` for a clutch that passes its torque 1:1.

    ``engine_rpm`` is the step's operating point, ``engine_end_rpm`` the speed at t_k (for the
    inertia term), ``clutch_torque_nm`` the torque the clutch carries to the engine, ``brake_w``
    friction-brake power already needed (the engine's closed-throttle surplus is added); all
    (T, len(cols)).
    """
    from .demand import _engine_side
    cols = np.asarray(cols, int)
    if cols.size == 0:
        return
    eng = vehicle.engine
    idle = eng.idle_rpm
    moving = ~table.standstill[:, None]
    n_e = np.where(moving, engine_rpm, idle)
    n_end = np.where((np.asarray(table.speed_mps) > 0)[:, None], engine_end_rpm, idle)
    alpha = step_rate(n_end * RPM_TO_RADPS, table.dt_s)
    tau_req = clutch_torque_nm + vehicle.engine_side_inertia_kg_m2 * alpha + vehicle.accessories.torque_nm(n_e)
    cyl = table.states.cylinder_index[cols]
    for c in np.unique(cyl):
        sel = cyl == c
        e = eng if c == 0 else (vehicle.deactivated_engine or eng)
        brake0 = np.zeros_like(n_e[:, sel]) if brake_w is None else np.asarray(brake_w)[:, sel]
        out = _engine_side(e, n_e[:, sel], tau_req[:, sel], brake0,
                           np.zeros((1, int(sel.sum())), dtype=bool), moving, table.standstill, idle,
                           table.min_map_kpa, opt, vehicle.converter, vehicle)
        fuel, tau_eng, tau_r, brake, reason, frac, tau_max = out
        k = cols[sel]
        table.fuel_g_per_s[:, k] = fuel
        table.engine_torque_nm[:, k] = tau_eng
        table.required_torque_nm[:, k] = tau_r
        table.brake_power_w[:, k] = brake
        table.reason[:, k] = reason
        table.torque_fraction[:, k] = frac
        table.full_load_torque_nm[:, k] = tau_max
        table.engine_speed_rpm[:, k] = n_e[:, sel]
        if table.engine_speed_end_rpm is not None:
            table.engine_speed_end_rpm[:, k] = n_end[:, sel]


def lowest_speed_for_torque_rpm(engine, torque_nm) -> np.ndarray:
    """Lowest engine speed from idle up whose full-load torque reaches ``torque_nm`` (max speed if none)."""
    grid = np.linspace(engine.idle_rpm, engine.max_rpm, 400)
    reach = np.maximum.accumulate(engine.max_torque_nm(grid))
    i = np.searchsorted(reach, np.asarray(torque_nm, float), side="left")
    return grid[np.minimum(i, grid.size - 1)]


def apply_dual_clutch(table: StateTable, vehicle, opt) -> None:
    """DCT launch and overlap slip and clutch drag on every state of a dual-clutch table."""
    dc = vehicle.clutch
    if dc is None:
        return
    from ..vehicle.clutch import clutch_slip_power_w, slipping_engine_speed_rpm
    sp = table.states
    cols = np.arange(sp.n_states)
    gear = sp.gear[None, :]
    ratio = np.asarray(vehicle.gearbox.ratios, float)[sp.gear - 1][None, :]
    dt = np.asarray(table.dt_s, float)[:, None]
    n_in = table.turbine_speed_rpm
    n_in_end = _input_end_rpm(table)
    moving = ~table.standstill[:, None]
    launch = np.isin(gear, dc.launch_gears)
    overlap = (np.asarray(sp.converter_modes)[sp.converter_index] == "slip")[None, :]
    share = dc.overlap_s / dt          # steps of overlap one overlap event stands for
    slip_launch = np.where(launch, dc.launch_slip(n_in / ratio), 0.0)
    slip_overlap = np.where(overlap, dc.overlap_slip(n_in / ratio), 0.0)
    slip = np.maximum(slip_launch, slip_overlap)
    slip_end = np.where(launch, dc.launch_slip(n_in_end / ratio), 0.0)
    slip_end = np.maximum(slip_end, np.where(overlap, dc.overlap_slip(n_in_end / ratio), 0.0))
    torque = table.turbine_torque_nm + dc.drag_torque_nm(n_in, moving)
    sign = np.where(torque >= 0.0, 1.0, -1.0)           # in overrun the engine runs slower than the clutch
    hold = gear <= 2                                    # the clutch slips at idle in the low gears
    n_e = slipping_engine_speed_rpm(n_in, sign * slip, vehicle.engine.idle_rpm, hold & moving)
    n_end = slipping_engine_speed_rpm(n_in_end, sign * slip_end, vehicle.engine.idle_rpm, hold)
    # while it slips below idle, the clutch lets the engine run at the lowest speed that can carry
    # the torque (a launch in 2nd, or a crawl), not only at idle
    n_carry = lowest_speed_for_torque_rpm(vehicle.engine, torque + vehicle.accessories.torque_nm(
        np.full(1, vehicle.engine.idle_rpm)))
    crawl = hold & moving & (n_in + sign * slip < vehicle.engine.idle_rpm) & (torque > 0)
    n_e = np.where(crawl, np.maximum(n_e, n_carry), n_e)
    n_end = np.where(crawl, np.maximum(n_end, n_carry), n_end)
    # overrun with the engine held at idle above the clutch speed: a slipping clutch cannot brake
    # the car (it would drive it), so it carries nothing and the friction brakes take the torque
    released = moving & (torque < 0.0) & (n_e > n_in + 1e-9)
    carried = np.where(released, 0.0, torque)
    brake = np.where(released, -torque * n_in * RPM_TO_RADPS, 0.0)
    recompute_columns(table, vehicle, cols, n_e, n_end, carried, opt, brake_w=brake)
    table.turbine_torque_nm[:] = torque
    table.clutch_slip_power_w = np.where(moving, clutch_slip_power_w(carried, table.engine_speed_rpm, n_in), 0.0)
    # one step in the overlap state is one overlap event of overlap_s: the fuel and slip energy
    # that the overlap adds to the closed clutch's (same gear) count share = overlap_s / dt times
    ov = np.flatnonzero(overlap[0])
    closed = np.array([sp.index(int(sp.gear[c]), "locked", sp.cylinder_modes[int(sp.cylinder_index[c])])
                       for c in ov], dtype=int)
    sh = np.broadcast_to(share, (table.n_steps, 1))
    f_c = table.fuel_g_per_s[:, closed]
    table.fuel_g_per_s[:, ov] = np.where(moving, f_c + sh * (table.fuel_g_per_s[:, ov] - f_c), table.fuel_g_per_s[:, ov])
    p_c = table.clutch_slip_power_w[:, closed]
    table.clutch_slip_power_w[:, ov] = p_c + sh * (table.clutch_slip_power_w[:, ov] - p_c)
    # the launch's share of it: slip in a closed-clutch state (which slips only while launching or
    # crawling: the launch gears' s_L, or the engine held at idle or at the speed that carries the
    # torque in gears 1-2, whichever gear the launch is in), and in an overlap state where the
    # launch slip or that hold sets the engine speed rather than the overlap slip
    held = n_e > n_in + sign * slip_overlap + 1e-9
    launching = ~overlap | (launch & (slip_launch >= slip_overlap)) | (hold & held)
    table.launch_slip_power_w = np.where(moving & launching, table.clutch_slip_power_w, 0.0)
    table.mesau_speed_rpm = np.where(moving, n_in, table.engine_speed_rpm)
    table.launch_phase = launch_phase(table, vehicle)


def launch_phase(table: StateTable, vehicle) -> np.ndarray:
    """Moving steps of each launch: from rest until the first launch gear's clutch would close.

    The launch clutch closes where its slip s_L reaches zero (first output speed of the table
    with zero slip); a launch ends at the first step whose end reaches that speed.
    """
    dc = vehicle.clutch
    g1 = min(dc.launch_gears)
    close_out = next((x for x, y in zip(dc.launch_output_rpm, dc.launch_slip_rpm) if y <= 0.0),
                     dc.launch_output_rpm[-1])
    col = table.states.index(g1, table.states.converter_modes[-1])
    out_end = _input_end_rpm(table)[:, col] / vehicle.gearbox.ratios[g1 - 1]
    v = np.asarray(table.speed_mps, float)
    phase = np.zeros(v.size, dtype=bool)
    on = False
    for k in range(v.size):
        if table.standstill[k]:
            on = True
            continue
        if on and v[k] > 0:
            phase[k] = True
            if out_end[k] >= close_out:
                on = False
        elif v[k] <= 0 and k > 0 and v[k - 1] <= 0:
            on = True
    return phase


def apply_deactivation_slip(table: StateTable, vehicle, opt) -> None:
    """Deactivated states with the converter slipping at the window's ``slip_rpm`` (Fig. 7-20)."""
    w = vehicle.deactivation
    conv = vehicle.converter
    sp = table.states
    if w is None or w.slip_rpm is None or conv is None or len(sp.cylinder_modes) < 2:
        return
    cols = np.flatnonzero((sp.cylinder_index == 1)
                          & (np.asarray(sp.converter_modes)[sp.converter_index] == "slip"))
    tau = table.turbine_torque_nm[:, cols]
    sign = np.where(tau >= 0, 1.0, -1.0)
    n_t = table.turbine_speed_rpm[:, cols]
    n_e = np.maximum(n_t + sign * w.slip_rpm, 0.0)   # converter clutch slip in the torque's direction
    n_end = np.maximum(_input_end_rpm(table)[:, cols] + sign * w.slip_rpm, 0.0)
    recompute_columns(table, vehicle, cols, n_e, n_end, tau, opt)


def deactivation_window(table: StateTable, vehicle) -> None:
    """``cylinder_window_ok`` of the deactivated states: speed window, gears, lock-up, no-fly zones."""
    sp = table.states
    if len(sp.cylinder_modes) < 2 or vehicle.deactivation is None:
        return
    from ..vehicle.deactivation import window_mask
    cols = np.flatnonzero(sp.cylinder_index == 1)
    ok = np.ones((table.n_steps, sp.n_states), dtype=bool)
    ok[:, cols] = window_mask(vehicle.deactivation, table.engine_speed_rpm[:, cols], table.mean_speed_mps,
                              sp.gear[cols], sp.converter_level[cols], table.standstill,
                              table.required_torque_nm[:, cols])
    table.cylinder_window_ok = ok


def finish(table: StateTable, vehicle, opt) -> StateTable:
    """Apply the clutch and deactivation steps to a core StateTable (in place); returns it."""
    apply_dual_clutch(table, vehicle, opt)
    apply_deactivation_slip(table, vehicle, opt)
    deactivation_window(table, vehicle)
    return table
