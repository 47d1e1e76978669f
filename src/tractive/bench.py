"""Fixed benchmark workloads for ``tractive bench`` (warm medians, JIT warm-up separate)."""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time

EIGHT_SPEED = {"gearbox.ratios": [4.71, 3.14, 2.10, 1.67, 1.29, 1.00, 0.84, 0.67],
               "gearbox.efficiency": 0.95, "gearbox.inertia_kg_m2": 0.05,
               "converter.lock_gears": [3, 4, 5, 6, 7, 8], "converter.slip_gears": [3, 4, 5, 6, 7, 8],
               "engine.deactivation_cylinders": 4}   # 8 gears x 3 converter x 2 cylinder modes = 48


#: untimed calls before a workload's timed ones, for at least this long: a process's first tens
#: of milliseconds of two-thread reverse-model calls run about 1.4 times slower (1.24 against
#: 0.90 ms for the pickup on UDDS), until the scheduler has the second thread on the other core
WARM_UP_S = 0.1


def _median_ms(fn, repeat: int) -> float:
    t_end = time.perf_counter() + WARM_UP_S
    fn()
    while time.perf_counter() < t_end:
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000.0)
    return round(statistics.median(times), 3)


def _fresh_process_ms(code: str, runs: int, env_extra: dict | None = None) -> float:
    """Median wall time (ms) of ``code`` run in a fresh interpreter, measured inside it."""
    import subprocess
    import sys
    env = dict(os.environ, **(env_extra or {}))
    times = []
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
        times.append(float(out.stdout.strip().splitlines()[-1]))
    return round(statistics.median(times), 1)


def _wall_ms(args: list[str], runs: int, env_extra: dict | None = None) -> float:
    """Median wall time (ms) of a command, start to exit (interpreter start-up included)."""
    import subprocess
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(args, capture_output=True, check=True, env=dict(os.environ, **(env_extra or {})))
        times.append((time.perf_counter() - t0) * 1000.0)
    return round(statistics.median(times), 1)


def _demand_scaling(vehicle, cycle, n_steps: int, runs: int = 3) -> dict:
    """ns per state-step of the reverse model at ``n_steps`` steps, and its peak memory per state-step.

    Timed as the UDDS figures are: each table is dropped before the next call, and ``ns`` is the
    median of ``runs`` warm calls. ``first_ns`` is the process's first call at this size, which
    also pays the operating system for its first gigabyte-sized allocation (on this kind of
    virtual machine that is mostly system time: zeroing and compacting fresh huge pages).
    """
    import tracemalloc

    import numpy as np

    from .cycles import DriveCycle
    from .reverse import demand
    reps = -(-n_steps // cycle.n_steps)
    step = float(cycle.time_s[1] - cycle.time_s[0])
    span = float(cycle.time_s[-1] - cycle.time_s[0]) + step
    t = (cycle.time_s[None, :] + span * np.arange(reps)[:, None]).ravel()[:n_steps]
    long = DriveCycle(f"{cycle.name}x{reps}", t, np.tile(cycle.speed_mps, reps)[:n_steps],
                      np.tile(cycle.grade, reps)[:n_steps])
    times = []
    n_ss = 0
    for _ in range(runs + 1):
        t0 = time.perf_counter()
        table = demand(vehicle, long)
        times.append(time.perf_counter() - t0)
        n_ss = table.n_steps * table.n_states
        del table                     # as a discarded UDDS table: the next call may reuse its memory
    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    table = demand(vehicle, long)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    del table
    return {"ns": round(statistics.median(times[1:]) * 1e9 / n_ss, 2),
            "first_ns": round(times[0] * 1e9 / n_ss, 2), "peak_b": round(peak / n_ss, 1)}


OPTIMIZE_ARGV = [sys.executable, "-m", "tractive.cli", "optimize", "-v", "pickup-v8-5at", "-c", "udds", "--json"]
IMPORT_CODE = ("import time; t = time.perf_counter(); import tractive.api, tractive.cycles, tractive.optimize, "
               "tractive.reverse, tractive.vehicle; print((time.perf_counter() - t) * 1000.0)")


def run_bench(repeat: int = 30) -> dict:
    """Fixed workloads. In-process figures are warm medians over ``repeat`` runs, on numba's
    code (started first, so that none runs an ahead-of-time build of :mod:`tractive.aot`;
    ``kernels`` says so);
    ``import_ms`` and ``cold_optimize_ms`` come from fresh processes (the latter with numba's
    cache warm and the ahead-of-time builds off), ``cold_optimize_aot_ms`` the same command
    with the current ahead-of-time build (None when there is none)."""
    import sys

    from . import aot, api
    from .cycles import get_cycle
    from .jit import _start_numba
    from .optimize import solve
    from .reverse import DemandOptions, demand
    from .vehicle import load_vehicle

    # every in-process workload on numba's code, as in a long-running process; otherwise the
    # first ones would run an ahead-of-time build (made for one-shot commands, single-threaded)
    # and the later ones numba's, whichever started it
    _start_numba()
    pickup = load_vehicle("pickup-v8-5at")
    udds = get_cycle("udds")
    rules = api.default_rules()

    t0 = time.perf_counter()
    table = demand(pickup, udds)
    solve(table, rules)
    first_ms = (time.perf_counter() - t0) * 1000.0   # includes numba cache load (or compile)

    runs = max(3, min(7, repeat // 5))
    res = {
        "machine": f"{platform.machine()} {os.cpu_count()} cpu, python {platform.python_version()}",
        "load_average_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "jit_warmup_ms": round(first_ms, 3),
        "import_ms": _fresh_process_ms(IMPORT_CODE, runs),
        "cold_help_ms": _wall_ms([sys.executable, "-m", "tractive.cli", "--help"], runs),
        "cold_optimize_ms": _wall_ms(OPTIMIZE_ARGV, runs, {"TRACTIVE_AOT": "off"}),
        "cold_optimize_aot_ms": (_wall_ms(OPTIMIZE_ARGV, runs, {"TRACTIVE_AOT": "on"})
                                 if aot.status()["current"] else None),
        "vehicle_build_ms": _median_ms(lambda: load_vehicle("pickup-v8-5at"), max(5, repeat // 3)),
        "demand_udds_pickup_ms": _median_ms(lambda: demand(pickup, udds), repeat),
        "optimize_udds_pickup_ms": _median_ms(lambda: solve(demand(pickup, udds), rules), repeat),
    }
    n_ss = udds.n_steps * table.n_states
    res["demand_udds_ns_per_state_step"] = round(res["demand_udds_pickup_ms"] * 1e6 / n_ss, 2)
    eight = pickup.modified(**EIGHT_SPEED)
    opts = DemandOptions()
    solve(demand(eight, udds, opts), rules)
    res["optimize_udds_48state_ms"] = _median_ms(lambda: solve(demand(eight, udds, opts), rules), repeat)
    res["states_48"] = demand(eight, udds, opts).n_states
    big = _demand_scaling(pickup, udds, 1_000_000)
    res["demand_1e6_steps_ns_per_state_step"] = big["ns"]
    res["demand_1e6_steps_first_ns_per_state_step"] = big["first_ns"]
    res["demand_peak_bytes_per_state_step"] = big["peak_b"]
    try:
        from .forward import performance
        suv = load_vehicle("suv-v6-5at")
        performance.run_wot(suv)
        res["wot_suv_ms"] = _median_ms(lambda: performance.run_wot(suv), max(5, repeat // 3))
    except (ImportError, AttributeError):
        pass
    # a matching sweep: 40 axle x engine-size configurations, UDDS + HWFET each, all cores
    from .studies.sweep import SweepSpec, run_sweep
    spec = SweepSpec(pickup.raw, {"final_drive.ratio": [3.07 + 0.1 * i for i in range(10)],
                                  "engine.parametric.displacement_l": [4.7, 5.2, 5.7, 6.2]}, source=pickup.source)
    sweep_s = []
    for _ in range(3):
        t0 = time.perf_counter()
        df = run_sweep(spec)
        sweep_s.append(time.perf_counter() - t0)
    res["sweep_40_configs_udds_hwfet_s"] = round(statistics.median(sweep_s), 3)
    res["sweep_config_median_ms"] = round(float(df.elapsed_ms.median()), 2)
    res["sweep_ok_configs"] = int((df.status == "ok").sum())
    # energy analysis of one hour of 10 Hz data (36,000 rows): CSV read + accounting
    import tempfile
    from pathlib import Path
    from .cycles import get_cycle as _cycle
    from .energy.accounting import analyse
    from .energy.measurement import read_measurement
    from .energy.synthetic import generate, repeat_cycle, write_measurement_csv
    hour = repeat_cycle(_cycle("udds").resample(0.1), 3)
    hour = type(hour)(hour.name, hour.time_s[:36000], hour.speed_mps[:36000], hour.grade[:36000])
    cols, _, _ = generate(pickup, hour)
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "hour.csv"
        write_measurement_csv(cols, f)
        analyse(pickup, read_measurement(f))
        res["energy_1h_10hz_ms"] = _median_ms(lambda: analyse(pickup, read_measurement(f)), max(3, repeat // 10))
    res["energy_rows"] = int(hour.n_steps)
    # stochastic-DP policy applied step by step (the value table from 60 iterations: speed, not quality)
    from .control.driver_chain import estimate_chain, trace_from_cycle
    from .control.policy import steps_per_second, train_policy
    pol = train_policy(pickup, estimate_chain([trace_from_cycle(udds)]), rules, max_iter=60)
    res["policy_steps_per_s"] = round(steps_per_second(table, pol, repeat=max(5, repeat)))
    from .jit import numba_started
    res["kernels"] = "numba" if numba_started() else "aot"
    res["repeat"] = repeat
    return res
