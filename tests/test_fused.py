"""The fused reverse-model kernel against the vectorised reference (its oracle), to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from tractive.cycles import DriveCycle, get_cycle
from tractive.reverse import DemandOptions, demand, demand_vectorised
from tractive.reverse.fused import demand_fused
from tractive.vehicle import build_vehicle, list_vehicles, load_vehicle

from conftest import synthetic_raw

FLOAT_FIELDS = ("fuel_g_per_s", "engine_speed_rpm", "engine_speed_end_rpm", "engine_torque_nm", "required_torque_nm",
                "turbine_speed_rpm", "turbine_torque_nm", "torque_fraction", "brake_power_w",
                "full_load_torque_nm")


def assert_same_table(ref, got):
    assert got.states == ref.states
    for name in FLOAT_FIELDS:
        a, b = getattr(ref, name), getattr(got, name)
        assert a.shape == b.shape, name
        # non-finite only where the reference is (the torque fraction of a degenerate limit)
        np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b), err_msg=name)
        fin = np.isfinite(a)
        scale = max(1.0, float(np.max(np.abs(a[fin])))) if fin.any() else 1.0
        np.testing.assert_allclose(b[fin], a[fin], rtol=1e-9, atol=1e-12 * scale, err_msg=name)
    np.testing.assert_array_equal(got.reason, ref.reason)
    np.testing.assert_array_equal(got.cylinder_window_ok, ref.cylinder_window_ok)
    for name in ("wheel_force_n", "wheel_power_w", "standstill", "dt_s", "mean_speed_mps"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


@pytest.mark.parametrize("name", list_vehicles())
@pytest.mark.parametrize("cycle", ["udds", "us06"])
def test_fused_equals_vectorised_on_every_built_in_vehicle(name, cycle):
    veh, cyc = load_vehicle(name), get_cycle(cycle)
    assert_same_table(demand_vectorised(veh, cyc), demand_fused(veh, cyc))


@pytest.mark.parametrize("opts", [
    DemandOptions(decel_fuel_cutoff=True, dfco_min_rpm=1200.0),
    DemandOptions(min_map_kpa=40.0, idle_in_drive=0.6),
    DemandOptions(cylinder_modes=2),
    DemandOptions(min_map_kpa=18.0, cylinder_modes=1),
    DemandOptions(engine_braking_feedback=False),
    DemandOptions(engine_braking_feedback=False, decel_fuel_cutoff=True),
])
@pytest.mark.parametrize("name", ["pickup-v8-5at", "sedan-v8-5at-mds", "coupe-i4-dct6"])
def test_fused_equals_vectorised_under_every_option(name, opts):
    veh, cyc = load_vehicle(name), get_cycle("udds")
    assert_same_table(demand_vectorised(veh, cyc, opts), demand_fused(veh, cyc, opts))


def _exotic_raw():
    """Every optional component path: slip table, efficiency maps, transfer case, A/C and fan, grade."""
    raw = synthetic_raw()
    raw["converter"]["slip_table_turbine_rpm"] = [800.0, 1500.0, 3000.0]
    raw["converter"]["slip_table_rpm"] = [80.0, 50.0, 30.0]
    n = len(raw["gearbox"]["ratios"])
    emap = {"torque_axis_nm": [0.0, 100.0, 400.0], "speed_axis_rpm": [0.0, 2000.0, 6000.0],
            "table": [[0.90, 0.93, 0.92], [0.95, 0.96, 0.95], [0.96, 0.97, 0.96]]}
    raw["gearbox"]["efficiency_maps"] = [emap] * n
    raw["gearbox"]["spin_loss_nm"] = 2.0
    raw["gearbox"]["spin_loss_nm_per_krpm"] = 0.7
    raw["final_drive"]["efficiency_map"] = emap
    raw["transfer_case"] = {"ratio": 1.0, "efficiency": 0.97, "inertia_kg_m2": 0.02}
    raw["accessories"] = {"ac_on": True, "ac_nm": 6.0, "ac_nm_per_krpm": 1.5, "fan_nm": 1.0,
                          "fan_nm_per_krpm2": 0.8, "alternator_current_a": 45.0}
    return raw


def test_fused_equals_vectorised_on_every_optional_component():
    veh = build_vehicle(_exotic_raw())
    base = get_cycle("udds")
    hilly = DriveCycle("hilly", base.time_s, base.speed_mps, 0.06 * np.sin(base.time_s / 40.0))
    for cyc in (base, hilly, get_cycle("us06").resample(0.5)):
        assert_same_table(demand_vectorised(veh, cyc), demand_fused(veh, cyc))


def test_demand_is_the_fused_kernel():
    veh, cyc = load_vehicle("pickup-v8-5at"), get_cycle("hwfet")
    a, b = demand(veh, cyc), demand_fused(veh, cyc)
    for name in FLOAT_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_wheel_demand_is_shared_between_bodies_alike_only_and_read_only():
    """The fused path memoises the wheel demand per (cycle, road load, wheel radius): a second
    powertrain of the same body reuses it, a different road load or cycle does not, and the
    shared arrays cannot be written."""
    import dataclasses

    from tractive.reverse.demand import wheel_demand
    from tractive.reverse.fused import _wheel_demand
    veh, cyc = load_vehicle("sedan-v6-5at"), get_cycle("udds")
    first = _wheel_demand(veh, cyc)
    assert _wheel_demand(veh, cyc) is first
    for got, ref in zip(first, wheel_demand(veh, cyc)):
        np.testing.assert_array_equal(got, ref)
        assert not got.flags.writeable
    heavier = dataclasses.replace(veh, roadload=dataclasses.replace(veh.roadload, mass_kg=veh.roadload.mass_kg + 500))
    other = _wheel_demand(heavier, cyc)
    assert other is not first
    np.testing.assert_array_equal(other.force_n, wheel_demand(heavier, cyc).force_n)
    assert not np.array_equal(other.force_n, first.force_n)
    assert _wheel_demand(veh, get_cycle("hwfet")) is not first
    t1, t2 = demand_fused(veh, cyc), demand_fused(veh, cyc)
    with pytest.raises(ValueError):
        t1.wheel_force_n[0] = 1.0
    np.testing.assert_array_equal(t1.wheel_power_w, t2.wheel_power_w)


def test_a_vehicle_used_before_gives_the_tables_of_a_fresh_one():
    """demand_fused keeps the kernel's vehicle-only arguments in ``vehicle.derived``, one entry
    per (state space, closed-throttle MAP, options): a vehicle already run over other cycles
    under other options gives, bit for bit, the table of a freshly built vehicle."""
    import dataclasses

    options = [DemandOptions(), DemandOptions(min_map_kpa=40.0, idle_in_drive=0.6),
               DemandOptions(engine_braking_feedback=False), DemandOptions(cylinder_modes=1)]
    used = load_vehicle("sedan-v8-5at-mds").modified()
    for opts in options:
        demand_fused(used, get_cycle("hwfet"), opts)
    assert len(used.derived) == len(options)
    cyc = get_cycle("udds")
    for opts in options:
        fresh = used.modified()
        assert not fresh.derived
        a, b = demand_fused(fresh, cyc, opts), demand_fused(used, cyc, opts)
        for name in FLOAT_FIELDS:
            np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
        np.testing.assert_array_equal(b.reason, a.reason)
    # a copy with another component starts without the original's tables
    assert not dataclasses.replace(used, accessories=used.accessories).derived


SPLIT_FIELDS = FLOAT_FIELDS + ("reason",)


@pytest.mark.parametrize("name", ["pickup-v8-5at", "sedan-v8-5at-mds", "coupe-i4-dct6"])
def test_two_threads_give_the_rows_of_one_run_bit_for_bit(name):
    """The second thread's run starts mid-cycle from a carry it computes from the two rows
    before its first: wherever the split falls (the second row, inside or at the edge of a
    block, at a stop, in a launch, in a deceleration, at the last row) the table is the
    one-thread table exactly, NaN for NaN."""
    veh, cyc = load_vehicle(name), get_cycle("udds")
    one = demand_fused(veh, cyc, split_at=0)
    v = np.asarray(cyc.speed_mps)
    stop = int(np.flatnonzero(v == 0)[30])
    launch = int(np.flatnonzero((v[:-1] == 0) & (v[1:] > 0))[3]) + 1
    decel = int(np.flatnonzero(np.diff(v) < -1.0)[10]) + 1
    for h in sorted({2, 3, 63, 64, 65, 130, stop, launch, launch + 1, decel, cyc.n_steps - 1}):
        two = demand_fused(veh, cyc, split_at=h)
        for field in SPLIT_FIELDS:
            np.testing.assert_array_equal(getattr(two, field), getattr(one, field), err_msg=f"{field}, split at {h}")


def test_the_split_falls_back_to_one_run_where_it_cannot_help():
    from tractive.reverse import fused
    assert fused._split_row(1370, 0) == 0 and fused._split_row(1370, 1) == 0 and fused._split_row(5, 5) == 0
    assert fused._split_row(1370, 700) == 700
    fused.set_threads(1)
    try:
        assert fused._split_row(1370, None) == 0
    finally:
        fused.set_threads(None)
    assert fused._split_row(fused.PARALLEL_MIN_STEPS - 1, None) == 0
    with pytest.raises(ValueError):
        fused.set_threads(3)


def _threads_in_worker(_):
    from tractive.reverse import fused
    return fused.threads()


def test_pool_workers_use_one_thread_per_call_and_a_forked_child_gets_its_own_helper():
    """A pool already has a process per core: its workers split no reverse-model call. A
    parent that has used the second thread forks children that start theirs afresh."""
    from tractive.reverse import fused
    from tractive.workers import process_pool
    veh, cyc = load_vehicle("pickup-v8-5at"), get_cycle("udds")
    demand_fused(veh, cyc, split_at=700)                 # the parent's second thread exists
    with process_pool(2) as ex:
        assert list(ex.map(_threads_in_worker, range(4))) == [1, 1, 1, 1]
        assert list(ex.map(_split_in_child, range(2))) == [True, True]
    assert fused._helper()._max_workers == 1


def _split_in_child(_):
    veh, cyc = load_vehicle("pickup-v8-5at"), get_cycle("hwfet")
    a, b = demand_fused(veh, cyc, split_at=0), demand_fused(veh, cyc, split_at=300)
    return bool(np.array_equal(a.fuel_g_per_s, b.fuel_g_per_s))


def test_two_threads_on_maps_grade_and_uneven_steps_give_the_one_run_table():
    """The split with the gearbox's static torque table (efficiency maps: its rows are split
    too), a grade and steps of uneven length (each row's own dt)."""
    veh = build_vehicle(_exotic_raw())
    base = get_cycle("udds")
    t = np.asarray(base.time_s, float)
    uneven = np.cumsum(np.r_[0.0, np.where(np.arange(t.size - 1) % 3 == 0, 0.5, 1.25)])
    cyc = DriveCycle("uneven hilly", uneven, np.asarray(base.speed_mps), 0.05 * np.sin(uneven / 30.0))
    one = demand_fused(veh, cyc, split_at=0)
    for h in (2, 500, 777, cyc.n_steps - 1):
        two = demand_fused(veh, cyc, split_at=h)
        for field in SPLIT_FIELDS:
            np.testing.assert_array_equal(getattr(two, field), getattr(one, field), err_msg=f"{field}, split at {h}")
