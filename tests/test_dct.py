"""Dual-clutch gearbox (dissertation section 7.4): launch slip, shift overlap, drag, launch rule."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

import tractive.api as tr
from tractive.cycles import DriveCycle, get_cycle
from tractive.errors import InputError
from tractive.optimize import Rules
from tractive.reverse import demand
from tractive.vehicle import load_vehicle

from conftest import assert_one_line_error, run_cli

LOSSLESS = {"gearbox.efficiency": 1.0, "gearbox.spin_loss_nm": 0.0, "gearbox.spin_loss_nm_per_krpm": 0.0,
            "final_drive.efficiency": 1.0, "clutch.drag_nm": 0.0, "clutch.drag_nm_per_krpm": 0.0,
            "accessories.alternator_current_a": 0.0, "accessories.power_steering_nm": 0.0,
            "accessories.power_steering_nm_per_krpm": 0.0}


@lru_cache(maxsize=None)
def _table(cycle: str):
    return demand(load_vehicle("coupe-i4-dct6"), get_cycle(cycle))


def _table_7_5(cycle: str) -> list[float]:
    tab = _table(cycle)
    rules = [Rules(beta_percent=50, mesau_rpm=0, launch_gear=None),        # unconstrained
             Rules(beta_percent=50, mesau_rpm=0, launch_gear=1),           # first-gear launch
             Rules(beta_percent=50, mesau_rpm=1100, launch_gear=1)]        # + MESAU 1,100 rpm
    return [tr.solve(tab, r).mpg for r in rules]


@pytest.mark.parametrize("cycle, min_launch_cost", [("cr-city", 0.005), ("udds", 0.01)])
def test_table_7_5_ordering_unconstrained_then_launch_then_mesau(cycle, min_launch_cost):
    free, launch, mesau = _table_7_5(cycle)
    assert free > launch > mesau
    assert 1.0 - launch / free >= min_launch_cost


def test_softer_launches_make_the_first_gear_rule_cost_more():
    """Launching in 2nd the clutch must carry 1/0.6 of 1st gear's torque while it slips, so the
    free DP launches in 2nd only where the launch is gentle. Every launch of the synthesised CR
    city trace is at 2.0-2.5 m/s^2; the dissertation's rolls drivers lag such a trace (driver
    filter 0.65 matched them, Table 4-11), and then more launches go to 2nd and the rule costs
    more (Table 7-5: 2.5 %)."""
    from tractive.cycles import driver_filter
    veh = load_vehicle("coupe-i4-dct6")
    cost, second = [], []
    for c in (1.0, 0.8, 0.65):
        tab = demand(veh, driver_filter(get_cycle("cr-city"), c))
        free = tr.solve(tab, Rules(beta_percent=50, mesau_rpm=0, launch_gear=None))
        first = tr.solve(tab, Rules(beta_percent=50, mesau_rpm=0, launch_gear=1))
        cost.append(1.0 - first.mpg / free.mpg)
        starts = np.flatnonzero(tab.standstill[:-1] & ~tab.standstill[1:]) + 1
        second.append(int(np.sum(free.gear[starts] == 2)))
    assert cost[0] < cost[1] < cost[2]
    assert second[0] <= second[1] <= second[2] and second[2] > second[0]
    assert cost[2] >= 0.01


def _launch_cycle():
    t = np.arange(0.0, 16.0)
    v = np.r_[np.zeros(4), np.minimum(np.arange(1, 13) * 0.8, 6.0)]
    return DriveCycle("launch", t, v, 0.0)


def _launch_books(overrides):
    veh = load_vehicle("coupe-i4-dct6", overrides)
    cyc = _launch_cycle()
    tab = demand(veh, cyc)
    s = tab.states.index(1, "locked")                  # held in first through the launch
    w = tab.step_s * ~tab.standstill
    w_e = tab.engine_speed_rpm[:, s] * np.pi / 30
    return veh, cyc, tab, s, w, float(np.sum(tab.required_torque_nm[:, s] * w_e * w))


def test_dct_launch_conserves_energy():
    """Engine work = clutch slip loss + wheel work + kinetic energy stored in every inertia
    (lossless stages, no accessories): the reference sums are taken from the trace's end speeds."""
    veh, cyc, tab, s, w, e_engine = _launch_books(LOSSLESS)
    slip = float(np.sum(tab.clutch_slip_power_w[:, s] * w))
    wheel = float(np.sum(tab.wheel_power_w * w))
    dl = veh.driveline
    w_wheel = cyc.speed_mps[-1] / dl.wheels.radius_m
    w_in = w_wheel * dl.final_drive.ratio * veh.gearbox.ratios[0]
    stored = (0.5 * (dl.wheels.inertia_kg_m2 + dl.wheels.half_shaft_inertia_kg_m2) * w_wheel ** 2
              + 0.5 * (dl.final_drive.inertia_kg_m2 + dl.driveshaft_inertia_kg_m2) * (w_wheel * dl.final_drive.ratio) ** 2
              + 0.5 * veh.gearbox.inertia_kg_m2[0] * w_in ** 2
              + 0.5 * veh.engine_side_inertia_kg_m2 * ((tab.engine_speed_end_rpm[-1, s] * np.pi / 30) ** 2
                                                       - (veh.engine.idle_rpm * np.pi / 30) ** 2))
    assert slip > 0.1 * e_engine                           # the launch really slips
    assert slip + wheel + stored == pytest.approx(e_engine, rel=5e-3)
    # the engine flares above the clutch during the launch, then the clutch closes
    n_e, n_in = tab.engine_speed_rpm[:, s], tab.turbine_speed_rpm[:, s]
    moving = ~tab.standstill
    assert np.all(n_e[moving] >= n_in[moving] - 1e-9)
    assert n_e[moving][0] > n_in[moving][0] + 500 and n_e[-1] == pytest.approx(n_in[-1])
    # with the real losses the engine does more work than without
    _, _, _, _, _, e_lossy = _launch_books({})
    assert e_lossy > e_engine * 1.03


def test_a_launch_in_second_is_booked_as_launch_slip():
    """The same gentle launch held in 1st and in 2nd: all the clutch slip of a closed-clutch
    state is launch slip, whichever gear launches (in 2nd the clutch holds the engine at idle
    until it closes; in 1st it follows the launch-slip table s_L). Before, a 2nd-gear launch
    was booked as shift-overlap slip, so free-launch runs showed little launch slip."""
    veh = load_vehicle("coupe-i4-dct6")
    tab = demand(veh, _launch_cycle())
    sp = tab.states
    moving = ~tab.standstill
    for g in (1, 2):
        s = sp.index(g, "locked")
        assert np.all(tab.reason[moving, s] == 0)
        slip = tab.clutch_slip_power_w[moving, s]
        assert slip[0] > 1e3                                  # the launch step slips
        np.testing.assert_array_equal(tab.launch_slip_power_w[moving, s], slip)
    # in an overlap state of a non-launch gear at cruise the slip is the overlap's alone
    hw = _table("hwfet")
    s4 = hw.states.index(4, "slip")
    cruise = ~hw.standstill & (hw.turbine_speed_rpm[:, s4] > veh.engine.idle_rpm + 200)
    assert cruise.sum() > 100 and hw.clutch_slip_power_w[cruise, s4].any()
    assert not hw.launch_slip_power_w[cruise, s4].any()


def test_every_shift_passes_through_the_overlap_slip_state():
    tab = _table("udds")
    sol = tr.solve(tab, Rules(beta_percent=50, mesau_rpm=1100))
    sp = tab.states
    gear = sp.gear[sol.path]
    mode = np.asarray(sp.converter_modes)[sp.converter_index[sol.path]]
    shifted = np.flatnonzero(np.diff(gear) != 0) + 1
    assert shifted.size > 20
    assert np.all(mode[shifted] == "slip")
    k = np.arange(sol.path.size)
    slip_w = tab.clutch_slip_power_w[k, sol.path]
    moving = ~tab.standstill
    assert np.all(slip_w[shifted][moving[shifted]] >= 0)
    up = shifted[np.diff(gear)[shifted - 1] > 0]
    assert np.median(slip_w[up]) > 0
    # MESAU is checked on the clutch (input) speed, not on the slipping engine's
    np.testing.assert_allclose(tab.mesau_speed_rpm[moving], tab.turbine_speed_rpm[moving])


def test_overlap_length_scales_the_overlap_slip_energy():
    cyc = get_cycle("hwfet")
    short = demand(load_vehicle("coupe-i4-dct6", {"clutch.overlap_s": 0.5}), cyc)
    long_ = demand(load_vehicle("coupe-i4-dct6", {"clutch.overlap_s": 1.0}), cyc)
    sp = long_.states
    s = sp.index(4, "slip")
    drive = (~long_.standstill) & (long_.turbine_torque_nm[:, s] > 20) & (long_.turbine_speed_rpm[:, s] > 1500)
    ratio = long_.clutch_slip_power_w[drive, s] / short.clutch_slip_power_w[drive, s]
    np.testing.assert_allclose(ratio, 2.0, rtol=1e-6)


def test_wet_clutch_drags_more_than_dry():
    cyc = get_cycle("hwfet")
    wet = demand(load_vehicle("coupe-i4-dct6", {"clutch.kind": "wet"}), cyc)
    dry = demand(load_vehicle("coupe-i4-dct6", {"clutch.kind": "dry"}), cyc)
    s = wet.states.index(6, "locked")
    cruise = (~wet.standstill) & (wet.reason[:, s] == 0)
    assert np.all(wet.fuel_g_per_s[cruise, s] >= dry.fuel_g_per_s[cruise, s])
    assert wet.fuel_g_per_s[cruise, s].sum() > dry.fuel_g_per_s[cruise, s].sum() * 1.002


def test_launch_gear_free_on_the_command_line():
    free = run_cli("optimize", "-v", "coupe-i4-dct6", "-c", "udds", "--launch-gear", "free", "--mesau-rpm", "0", "--json")
    first = run_cli("optimize", "-v", "coupe-i4-dct6", "-c", "udds", "--launch-gear", "1", "--mesau-rpm", "0", "--json")
    import json
    a, b = json.loads(free.stdout), json.loads(first.stdout)
    assert a["mpg"] > b["mpg"]
    assert a["clutch_slip_kj"]["launch"] > 0 and a["clutch_slip_kj"]["overlap"] > 0
    bad = run_cli("optimize", "-v", "coupe-i4-dct6", "-c", "udds", "--launch-gear", "second")
    assert_one_line_error(bad, "launch gear", "free")


@pytest.mark.parametrize("over, needle", [
    ({"clutch.launch_output_rpm": [0, 300, 200], "clutch.launch_slip_rpm": [900, 300, 0]}, "increase"),
    ({"clutch.launch_output_rpm": [0, 300]}, "equal lengths"),
    ({"clutch.launch_gears": [7]}, "launch_gears"),
])
def test_bad_clutch_tables_are_input_errors(over, needle):
    with pytest.raises(InputError, match=needle):
        load_vehicle("coupe-i4-dct6", over)


def test_clutch_section_needs_a_gearbox_without_converter():
    with pytest.raises(InputError, match="clutch"):
        load_vehicle("pickup-v8-5at", {"clutch.kind": "wet"})
