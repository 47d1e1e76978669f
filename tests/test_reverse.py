"""Reverse model: energy bookkeeping, converter inversion, steady-state trends, limits."""

from __future__ import annotations

import numpy as np
import pytest

from tractive.cycles import DriveCycle, get_cycle
from tractive.reverse import DemandOptions, demand
from tractive.reverse.table import ABOVE_FULL_LOAD, BELOW_IDLE, OK
from tractive.units import MPH_TO_MPS
from tractive.vehicle import build_vehicle, load_vehicle

from conftest import synthetic_raw


def _lossless_raw():
    raw = synthetic_raw()
    raw["final_drive"].update(efficiency=1.0, inertia_kg_m2=0.0)
    raw["driveshaft"]["inertia_kg_m2"] = 0.0
    raw["wheels"]["inertia_kg_m2"] = 0.0
    raw["gearbox"].update(efficiency=1.0, inertia_kg_m2=0.0, spin_loss_nm=0.0)
    raw["converter"].update(impeller_inertia_kg_m2=0.0, turbine_inertia_kg_m2=0.0)
    raw["engine"]["inertia_kg_m2"] = 0.0
    raw["accessories"] = {"alternator_current_a": 0.0, "power_steering_nm": 0.0, "power_steering_nm_per_krpm": 0.0}
    # closed-throttle torque far below anything the trace asks, so the engine never clamps
    tm = raw["engine"]["torque_map"]
    tm["torque_nm"] = np.linspace(-2000, 520, 40).tolist()
    tm["fuel_g_per_s"] = (np.ones((len(tm["speed_rpm"]), 40)) * 0.5).tolist()
    tm["closed_throttle_torque_nm"] = [-1900.0] * len(tm["speed_rpm"])
    return raw


def test_lossless_driveline_engine_power_equals_wheel_power():
    veh = build_vehicle(_lossless_raw())
    cyc = get_cycle("udds")
    table = demand(veh, cyc)
    sp = table.states
    w_e = table.engine_speed_rpm * np.pi / 30
    p_engine = table.required_torque_nm * w_e
    moving = ~table.standstill
    for s in range(sp.n_states):
        if sp.converter_modes[sp.converter_index[s]] != "locked":
            continue
        np.testing.assert_allclose(p_engine[moving, s], table.wheel_power_w[moving], rtol=1e-9, atol=1e-6)


def test_lossless_open_converter_power_scales_with_converter_efficiency():
    veh = build_vehicle(_lossless_raw())
    cyc = get_cycle("udds")
    table = demand(veh, cyc)
    s = table.states.index(2, "open")
    n_e, n_t = table.engine_speed_rpm[:, s], table.turbine_speed_rpm[:, s]
    drive = (~table.standstill) & (table.wheel_power_w > 2000) & (n_e > veh.engine.idle_rpm + 1)
    sr = n_t[drive] / n_e[drive]
    p_e = table.required_torque_nm[drive, s] * n_e[drive] * np.pi / 30
    eta = veh.converter.efficiency(sr)
    np.testing.assert_allclose(p_e * eta, table.wheel_power_w[drive], rtol=5e-3)
    assert np.all(p_e > table.wheel_power_w[drive])   # an open converter always loses power


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_converter_inversion_reproduces_forward_k_factor(sign):
    conv = load_vehicle("pickup-v8-5at").converter
    rng = np.random.default_rng(7)
    n_t = rng.uniform(300.0, 3000.0, 400)
    t_t = sign * rng.uniform(5.0, 450.0 if sign > 0 else 200.0, 400)
    n_e, t_e, sr = conv.invert_open(n_t, t_t)
    inside = (sr > conv.speed_ratio[0]) & (sr < 0.979) if sign > 0 else (sr > 1.021) & (sr < 1.99)
    assert inside.mean() > 0.6
    n_t2, t_e2, t_t2 = conv.forward(n_e[inside], sr[inside])
    np.testing.assert_allclose(n_t2, n_t[inside], rtol=5e-3)
    np.testing.assert_allclose(t_e2, t_e[inside], rtol=5e-3)
    np.testing.assert_allclose(t_t2, t_t[inside], rtol=5e-3)
    if sign < 0:
        assert np.all(sr > 1.0)           # overrun: turbine faster than impeller


def _steady(grade: float) -> DriveCycle:
    n = 301
    return DriveCycle(name=f"65mph-{grade:g}", time_s=np.arange(n, dtype=float),
                      speed_mps=np.full(n, 65 * MPH_TO_MPS), grade=np.full(n, grade))


def test_pickup_65mph_locked_beats_open_and_grade_raises_fuel():
    veh = load_vehicle("pickup-v8-5at")
    level, hill = demand(veh, _steady(0.0)), demand(veh, _steady(0.03))
    sp = level.states
    for g in (3, 4, 5):
        for tab in (level, hill):
            o, lu = sp.index(g, "open"), sp.index(g, "locked")
            assert tab.fuel_g_per_s[10:, lu].mean() < tab.fuel_g_per_s[10:, o].mean()
        for mode in ("open", "locked"):
            s = sp.index(g, mode)
            assert hill.fuel_g_per_s[10:, s].mean() > level.fuel_g_per_s[10:, s].mean()
            assert np.all(level.reason[10:, s] == OK)


def test_limits_are_flagged():
    veh = load_vehicle("pickup-v8-5at")
    table = demand(veh, get_cycle("udds"))
    sp = table.states
    moving = ~table.standstill
    # 5th gear locked at low vehicle speed is below idle
    s = sp.index(5, "locked")
    low = moving & (table.speed_mps < 5.0)
    assert np.all(table.reason[low, s] == BELOW_IDLE)
    # US06 hard accelerations exceed full load in top gear locked at low speed
    t2 = demand(veh, get_cycle("us06"))
    assert np.any(t2.reason == ABOVE_FULL_LOAD)
    # the engine never produces less than its closed-throttle torque
    ct = veh.engine.closed_throttle_torque_nm(table.engine_speed_rpm, table.min_map_kpa)
    assert np.all(table.engine_torque_nm[moving] >= ct[moving] - 1e-6)
    # braking shows up where the trace decelerates harder than closed throttle can
    assert table.brake_power_w.max() > 10_000
    assert np.all(table.brake_power_w >= 0)


def test_standstill_idles_in_every_state():
    veh = load_vehicle("pickup-v8-5at")
    table = demand(veh, get_cycle("udds"))
    st = table.standstill
    assert st.sum() > 100
    assert np.all(table.engine_speed_rpm[st] == veh.engine.idle_rpm)
    assert np.ptp(table.fuel_g_per_s[st], axis=1).max() == 0.0


def test_min_map_controls_engine_braking():
    veh = load_vehicle("pickup-v8-5at")
    t25 = demand(veh, get_cycle("udds"), DemandOptions(min_map_kpa=25))
    t30 = demand(veh, get_cycle("udds"), DemandOptions(min_map_kpa=30))
    # higher closed-throttle MAP: less engine braking, more fuel at closed throttle
    assert t30.fuel_g_per_s.sum() > t25.fuel_g_per_s.sum()


def test_dfco_cuts_fuel_only_on_closed_throttle():
    veh = load_vehicle("pickup-v8-5at")
    base = demand(veh, get_cycle("udds"))
    cut = demand(veh, get_cycle("udds"), DemandOptions(decel_fuel_cutoff=True))
    assert np.all(cut.fuel_g_per_s <= base.fuel_g_per_s + 1e-12)
    changed = cut.fuel_g_per_s < base.fuel_g_per_s
    assert changed.any()
    assert np.all(base.required_torque_nm[changed] <= base.engine_torque_nm[changed] + 1e-9)


def test_torque_dependent_gearbox_efficiency_is_solved_implicitly():
    from tractive.vehicle.transmit import input_torque_nm
    raw = synthetic_raw()
    # efficiency rises with input torque: 0.80 at 0 N m to 0.97 at 400 N m
    maps = [{"torque_axis_nm": [0.0, 100.0, 400.0], "speed_axis_rpm": [0.0, 6000.0],
             "table": [[0.80, 0.80], [0.92, 0.92], [0.97, 0.97]]} for _ in range(5)]
    raw["gearbox"].update(efficiency_maps=maps, inertia_kg_m2=0.0, spin_loss_nm=0.0)
    veh = build_vehicle(raw)
    cyc = get_cycle("udds")
    from tractive.reverse.demand import wheel_demand
    wd = wheel_demand(veh, cyc)
    tau_o, w_o, a_o = veh.driveline.transmission_output(wd.torque_nm, wd.speed_radps, wd.accel_radps2)
    tau_in, _, _ = veh.gearbox.input(tau_o, w_o, a_o)
    eff = veh.gearbox.efficiencies[1](np.abs(tau_in[:, 1]), w_o * 1.7 * 30 / np.pi)
    # the fixed point: tau_in = tau_out / (R eta(tau_in)) holds to well under 0.1 %
    np.testing.assert_allclose(tau_in[:, 1], input_torque_nm(tau_o, 1.7, eff), rtol=1e-3, atol=1e-3)


def test_transfer_case_adds_loss():
    base = build_vehicle(synthetic_raw())
    awd = build_vehicle(synthetic_raw(**{"transfer_case.efficiency": 0.95, "transfer_case.inertia_kg_m2": 0.05}))
    cyc = get_cycle("hwfet")
    s = base.n_gears * 2 + 4          # 5th gear locked
    assert demand(awd, cyc).fuel_g_per_s[:, s].sum() > demand(base, cyc).fuel_g_per_s[:, s].sum() * 1.02


def test_engine_map_axis_must_increase():
    from tractive.errors import InputError
    from tractive.vehicle.engine import Engine
    with pytest.raises(InputError, match="engine.map_kpa.*increasing"):
        Engine.from_map_tables(speed_rpm=[600, 2000, 4000], map_kpa=[20, 100, 60],
                               torque_nm=np.zeros((3, 3)), fuel_g_per_s=np.ones((3, 3)), idle_rpm=600,
                               max_rpm=4000, inertia_kg_m2=0.1, displacement_l=2.0, cylinders=4)


def test_idle_in_drive_adds_stalled_converter_drag_at_stops():
    veh = load_vehicle("pickup-v8-5at")
    neutral = demand(veh, get_cycle("udds"))
    drive = demand(veh, get_cycle("udds"), DemandOptions(idle_in_drive=1.0))
    st = neutral.standstill
    drag = (veh.engine.idle_rpm / veh.converter.k_factor(0.0)) ** 2
    np.testing.assert_allclose(drive.engine_torque_nm[st] - neutral.engine_torque_nm[st], drag, rtol=1e-9)
    assert np.all(drive.fuel_g_per_s[st] > neutral.fuel_g_per_s[st])
    np.testing.assert_array_equal(drive.fuel_g_per_s[~st], neutral.fuel_g_per_s[~st])


def _overrun_inputs(veh, gears=(1, 2)):
    """Turbine speed and torque of the open converter in the given gears over UDDS, moving."""
    from tractive.reverse.demand import wheel_demand
    from tractive.units import RADPS_TO_RPM
    cyc = get_cycle("udds")
    wd = wheel_demand(veh, cyc)
    tau_o, w_o, a_o = veh.driveline.transmission_output(wd.torque_nm, wd.speed_radps, wd.accel_radps2)
    tau_t, w_t, a_t = veh.gearbox.input(tau_o, w_o, a_o)
    tau_t = tau_t + veh.converter.turbine_inertia_kg_m2 * a_t
    cols = [g - 1 for g in gears]
    moving = ~wd.standstill
    return (w_t[moving][:, cols] * RADPS_TO_RPM).ravel(), tau_t[moving][:, cols].ravel()


def test_closed_throttle_speed_is_where_the_balance_changes_sign_where_plain_passes_cycle():
    """In overrun an open converter can need more braking than the closed-throttle engine
    gives; its speed is then where the converter and closed-throttle balance h(n) = g(n) - n
    is zero (section 4.3.1.3). Where g's slope exceeds one, or g jumps (the engine's
    closed-throttle torque less its accessories changes sign, and the converter's inversion
    goes from the drive to the overrun branch), eight plain passes end on a 2-cycle of two
    speeds some 4 % apart, an arbitrary one of them. The model's speed is a root of h or the
    point where it changes sign, in the numpy reference here (the compiled kernel equals it
    to 1e-9, tests/test_fused.py)."""
    from tractive.reverse.demand import _closed_throttle_step, _open_converter
    veh = load_vehicle("pickup-v8-5at")
    conv, eng = veh.converter, veh.engine
    n_t, tau_t = _overrun_inputs(veh)
    alpha = np.zeros_like(n_t)
    acc, idle, i_eng, mm = veh.accessories.torque_nm, eng.idle_rpm, veh.engine_side_inertia_kg_m2, eng.default_min_map_kpa
    n_e, _, _ = _open_converter(conv, eng, acc, n_t, tau_t, np.ones_like(n_t), idle, i_eng, mm,
                                np.ones(n_t.shape, bool), alpha_radps2=alpha)
    n_free, t_free, _ = conv.invert_open(n_t, tau_t)
    clamp = (n_free >= idle) & (t_free + acc(n_free) < eng.closed_throttle_torque_nm(n_free, mm))
    assert clamp.sum() > 100

    def h(n):
        return _closed_throttle_step(conv, eng, acc, n, n_t[clamp], tau_t[clamp], alpha[clamp], idle, i_eng, mm) - n

    def is_root(n):
        d = 1e-7 * n
        return (np.abs(h(n)) <= 1e-9 * n) | ((h(n - d) >= 0) & (h(n + d) <= 0)) | ((h(n - d) <= 0) & (h(n + d) >= 0))

    # the plain passes alone end off the balance on some states
    n = n_free[clamp]
    for _ in range(8):
        n = h(n) + n
    assert (~is_root(n)).sum() >= 5
    # the model: on it everywhere
    assert is_root(n_e[clamp]).all()
