"""``tractive policy train|run``: a stationary gear policy from stochastic DP, and driving with it."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Optional

import typer

from ..errors import InputError
from ..validate import dumps_json

group = typer.Typer(add_completion=False, no_args_is_help=True,
                    help="Stochastic-DP gear policy: train on drive traces, run on a cycle it has not seen.")


def _specs(text: str) -> list[str]:
    items = [c.strip() for c in text.split(",") if c.strip()]
    if not items:
        raise InputError("name at least one cycle or drive log", field="cycles")
    return items


@group.command("train")
def train_cmd(
    vehicle: str = typer.Option(..., "--vehicle", "-v", help="built-in vehicle name or TOML path"),
    cycles: str = typer.Option(..., "--cycles", help="traces to learn the driver from: cycle names, cycle CSVs "
                                                     "or measured drives / OBD logs, comma-separated"),
    out: Path = typer.Option(..., "--out", help="policy file to write (must not exist)"),
    gamma: float = typer.Option(0.98, "--gamma", help="discount factor per 1 s step"),
    penalty_g: float = typer.Option(2.0, "--penalty-g", help="training cost of a state that cannot follow the "
                                                             "demand, grams"),
    beta_percent: float = typer.Option(50.0, "--beta-percent", help="busyness penalty, %% of fuel (eq. 4-29)"),
    mesau_rpm: float = typer.Option(1100.0, "--mesau-rpm", help="minimum engine speed after upshift"),
    json_out: bool = typer.Option(False, "--json", help="print one JSON object"),
):
    """Estimate the driver's Markov chain from traces and solve the stochastic DP for a policy."""
    from .. import api
    from ..control.driver_chain import estimate_chain, load_trace
    from ..control.policy import train_policy
    from ..report.output import safe_output_file
    from ..validate import number
    safe_output_file(out)
    number(gamma, "gamma", lo=0.0, hi=1.0, lo_open=True, hi_open=True, what="discount factor")
    number(penalty_g, "penalty-g", lo=0.0, hi=1e4, unit="g", what="penalty")
    number(beta_percent, "beta-percent", lo=0.0, hi=100.0, unit="%", what="beta percent")
    number(mesau_rpm, "mesau-rpm", lo=0.0, hi=10000.0, unit="rpm", what="MESAU")
    specs = _specs(cycles)
    t0 = time.perf_counter()
    veh = api.as_vehicle(vehicle)
    rules = api.default_rules(beta_percent=beta_percent, mesau_rpm=mesau_rpm)
    rules.validated(veh.n_gears)
    traces = [load_trace(s) for s in specs]
    chain = estimate_chain(traces)
    pol = train_policy(veh, chain, rules, gamma, penalty_g=penalty_g)
    pol.sources = specs
    pol.save(out)
    elapsed = time.perf_counter() - t0
    res = {"vehicle": veh.name, "policy": str(out), "traces": [t.name for t in traces],
           "transitions": int(round(float(sum(int((~t.segment_start).sum()) - 1 for t in traces)))),
           "speed_nodes": int(pol.speed_nodes_mps.size), "accel_nodes": int(pol.accel_nodes_mps2.size),
           "states": len(pol.state_labels), "gamma": gamma, "iterations": pol.iterations,
           "residual_g": round(pol.residual, 6), "elapsed_s": round(elapsed, 2), "status": "ok"}
    if json_out:
        sys.stdout.write(dumps_json(res) + "\n")
        return
    print(f"{veh.name}: driver chain from {', '.join(res['traces'])} ({res['transitions']} steps); "
          f"stochastic DP over {res['speed_nodes']} x {res['accel_nodes']} speed x acceleration nodes x "
          f"{res['states']} states, gamma {gamma:g}: {pol.iterations} iterations")
    print(f"policy written to {out} ({elapsed:.1f} s)")


@group.command("run")
def run_cmd(
    vehicle: str = typer.Option(..., "--vehicle", "-v", help="built-in vehicle name or TOML path"),
    policy: Path = typer.Option(..., "--policy", help="policy file from 'tractive policy train'"),
    cycle: str = typer.Option(..., "--cycle", "-c", help="built-in cycle name or CSV path"),
    json_out: bool = typer.Option(False, "--json", help="print one JSON object"),
    csv: Optional[Path] = typer.Option(None, "--csv", help="write the per-step run to this CSV (must not exist)"),
):
    """Drive a cycle with the policy step by step; compare with the DP and the extracted schedule."""
    from .. import api
    from ..control.policy import Policy, run_policy, steps_per_second
    from ..report.output import safe_output_file
    from ..validate import pct_change
    if csv is not None:
        safe_output_file(csv, inputs=[p for p in (policy, vehicle, cycle) if Path(p).exists()])
    pol = Policy.load(policy)
    veh = api.as_vehicle(vehicle)
    table = api.state_table(veh, cycle)
    run = run_policy(table, pol)
    sol = run.solution
    rules = sol.rules
    dp = api.solve(table, rules)
    rate = steps_per_second(table, pol)
    sched, sched_infeasible = _schedule_run(veh, pol, table, rules)
    infeasible = int(sol.infeasible_steps.size)
    status = "rule_violation" if run.stuck_steps else ("infeasible" if infeasible else "ok")
    out = {"vehicle": veh.name, "cycle": table.cycle_name, "policy": str(policy), "trained_on": pol.sources,
           "mpg": round(sol.mpg, 3), "fuel_g": round(sol.fuel_g, 2), "objective_g": round(sol.objective_g, 2),
           "dp_mpg": round(dp.mpg, 3), "dp_fuel_g": round(dp.fuel_g, 2), "dp_objective_g": round(dp.objective_g, 2),
           "gap_pct": pct_change(sol.mpg, dp.mpg),                   # None on a trace that never moves
           "objective_gap_pct": pct_change(sol.objective_g, dp.objective_g),
           "schedule_mpg": sched, "schedule_infeasible_steps": sched_infeasible,
           "shifts": sol.shifts, "dp_shifts": dp.shifts,
           "lockup_events": sol.lockup_events, "infeasible_steps": infeasible,
           "dp_infeasible_steps": int(dp.infeasible_steps.size), "rule_violations": run.stuck_steps,
           "steps_per_s": round(rate), "status": status}
    if csv is not None:
        sol.to_csv(csv)
    if json_out:
        sys.stdout.write(dumps_json(out) + "\n")
        return
    print(f"{veh.name} on {table.cycle_name} with the policy trained on {', '.join(pol.sources)}: "
          f"{out['mpg']:.2f} mpg, {out['shifts']} shifts, infeasible steps {infeasible}, "
          f"rule violations {run.stuck_steps}")
    gap = "-" if out["gap_pct"] is None else f"{out['gap_pct']:+.2f} %"
    ogap = "-" if out["objective_gap_pct"] is None else f"{out['objective_gap_pct']:+.2f} %"
    print(f"deterministic DP (knows the whole cycle): {out['dp_mpg']:.2f} mpg, {dp.shifts} shifts; "
          f"policy {gap} in mpg, {ogap} in fuel + busyness penalties")
    if sched is not None:
        sgap = pct_change(sched, dp.mpg)
        print(f"schedule extracted from the DP on the training cycles: {sched:.2f} mpg "
              f"({'-' if sgap is None else f'{sgap:+.2f} %'}), infeasible steps {sched_infeasible}")
    print(f"{rate / 1e6:.1f} million policy steps per second")


def _schedule_run(veh, pol, table, rules) -> tuple[float | None, int | None]:
    """The shift schedule extracted from the DP on the policy's training cycles, driven on this cycle."""
    from .. import api
    from ..control.driver_chain import load_trace
    from ..studies.schedule import fit_schedule, run_schedule
    sols = []
    for spec in pol.sources:
        try:
            trace = load_trace(spec)
            if not trace.segment_start[1:].any():          # a cycle, not a measured drive with gaps
                sols.append(api.optimize(veh, spec, rules))
        except InputError:
            continue
    if not sols:
        return None, None
    rb = run_schedule(table, fit_schedule(sols), rules)
    return round(rb.mpg, 3), int(rb.infeasible_steps.size)


def register(target: typer.Typer) -> None:
    target.add_typer(group, name="policy")
