"""``tractive sweep``: powertrain matching over many configurations."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Optional

import typer

from ..errors import InputError


def register(app: typer.Typer) -> None:
    _register_sweep(app)
    _register_schedule(app)
    _register_pedal(app)
    _register_criteria(app)
    _register_compare(app)


def _register_sweep(app: typer.Typer) -> None:
    @app.command("sweep")
    def sweep_cmd(
        vehicle: str = typer.Option(..., "--vehicle", "-v", help="built-in vehicle name or TOML path"),
        vary: list[str] = typer.Option(..., "--vary", help="PATH=VALUES, e.g. final_drive.ratio=2.73:4.10:0.1 "
                                                           "(repeat for a grid)"),
        cycles: str = typer.Option("udds,hwfet", "--cycles", help="comma-separated cycles"),
        performance: bool = typer.Option(False, "--performance", help="also run the WOT model (0-60 mph)"),
        jobs: Optional[int] = typer.Option(None, "--jobs", help="worker processes (default: all cores)"),
        out: Optional[Path] = typer.Option(None, "--out", help="write all rows to this CSV (must not exist)"),
        json_out: bool = typer.Option(False, "--json", help="print the rows as one JSON object"),
    ):
        """Sweep vehicle-file values; every configuration gets its own optimal control (section 7.5)."""
        from ..api import as_vehicle
        from ..cycles import load_cycle
        from ..report.output import write_frame_csv
        from ..studies.sweep import SweepSpec, parse_axis, run_sweep
        from ..validate import dumps_json, jobs_option, output_file
        output_file(out, "out", inputs=[vehicle] if Path(vehicle).exists() else [])
        jobs = jobs_option(jobs)
        axes = dict(parse_axis(v) for v in vary)
        cyc = tuple(c.strip() for c in cycles.split(",") if c.strip())
        if not cyc:
            raise InputError("name at least one cycle", field="cycles")
        for c in cyc:
            load_cycle(c)                      # fail fast on an unknown cycle
        veh = as_vehicle(vehicle)
        spec = SweepSpec(veh.raw, axes, cyc, performance, source=veh.source)
        t0 = time.perf_counter()
        if json_out:
            df = run_sweep(spec, jobs)
        else:
            from rich.progress import Progress
            with Progress(transient=True, disable=not sys.stderr.isatty()) as bar:
                task = bar.add_task(f"{spec.n_configs} configurations", total=spec.n_configs)
                df = run_sweep(spec, jobs, on_progress=lambda n: bar.advance(task, n))
        elapsed = time.perf_counter() - t0
        if out is not None:
            write_frame_csv(df, out, exclusive=True)
        key = "combined_mpg" if "combined_mpg" in df else f"{cyc[0]}_mpg"
        n_ok = int((df.status == "ok").sum()) if "status" in df else 0
        if json_out:
            sys.stdout.write(dumps_json({"vehicle": veh.name, "status": "ok" if n_ok == len(df) else "infeasible",
                                         "configurations": len(df), "configurations_ok": n_ok,
                                         "elapsed_s": round(elapsed, 3),
                                         "rows": df.to_dict(orient="records")}) + "\n")
            return
        from rich.console import Console
        from rich.table import Table
        ok = df[df.status == "ok"].sort_values(key, ascending=False) if key in df else df.iloc[0:0]
        cols = list(axes) + [c for c in df.columns if c.endswith("_mpg") or c in ("t_0_60_mph_s",)]
        t = Table(*(_short(c) for c in cols), title=f"{veh.name}: {len(df)} configurations, best {min(10, len(ok))} by {key}")
        for _, r in ok.head(10).iterrows():
            t.add_row(*(f"{r[c]:.4g}" if c in axes else f"{r[c]:.2f}" if isinstance(r[c], float)
                        else str(r[c]) for c in cols))
        con = Console()
        con.print(t)
        skipped = int((df.status != "ok").sum())
        con.print(f"{len(df)} configurations x {len(cyc)} cycles in {elapsed:.1f} s "
                  f"({elapsed / max(len(df), 1) * 1000:.0f} ms each, all cores); {skipped} skipped"
                  + (f"; rows in {out}" if out else ""))


_LABELS = {"final_drive.ratio": "axle", "engine.parametric.displacement_l": "displ. L",
           "engine.parametric.rated_power_kw": "power kW", "vehicle.mass_kg": "mass kg",
           "combined_mpg": "comb. mpg", "t_0_60_mph_s": "0-60 s", "udds_mpg": "UDDS mpg", "hwfet_mpg": "HWFET mpg",
           "us06_mpg": "US06 mpg"}


def _register_schedule(app: typer.Typer) -> None:
    @app.command("schedule")
    def schedule_cmd(
        vehicle: str = typer.Option(..., "--vehicle", "-v", help="built-in vehicle name or TOML path"),
        cycles: str = typer.Option("udds,hwfet", "--cycles", help="cycles to learn the schedule from"),
        json_out: bool = typer.Option(False, "--json", help="print one JSON object"),
        report: Optional[Path] = typer.Option(None, "--report", help="write schedule.png and schedule.csv here"),
        out_file: Optional[Path] = typer.Option(None, "--out", help="write the schedule as a calibration TOML "
                                                                   "(tractive assess --calibration; must not exist)"),
    ):
        """Extract a shift and lock-up schedule from the DP optimum and drive the cycles with it (section 5.2)."""
        from .. import api
        from ..report.output import prepare_report_dir, write_frame_csv
        from ..studies.schedule import fit_schedule, plot_schedule, run_schedule
        from ..validate import dumps_json, pct_change
        cyc = [c.strip() for c in cycles.split(",") if c.strip()]
        if not cyc:
            raise InputError("name at least one cycle", field="cycles")
        if out_file is not None:
            from ..report.output import safe_output_file
            safe_output_file(out_file)
        d = prepare_report_dir(report, ["schedule.png", "schedule.csv"]) if report is not None else None
        t0 = time.perf_counter()
        veh = api.as_vehicle(vehicle)
        sols = [api.optimize(veh, c) for c in cyc]
        for s in sols:
            if s.distance_m <= 0:
                raise InputError(f"cycle '{s.table.cycle_name}' never moves; a schedule needs driving",
                                 field="cycles")
        sch = fit_schedule(sols)
        rows = []
        for s in sols:
            rb = run_schedule(s.table, sch, s.rules)
            bad = int(rb.infeasible_steps.size) + int(s.infeasible_steps.size)
            rows.append({"cycle": s.table.cycle_name, "status": "ok" if bad == 0 else "infeasible",
                         "dp_mpg": round(s.mpg, 3), "schedule_mpg": round(rb.mpg, 3),
                         "gap_pct": pct_change(rb.mpg, s.mpg), "dp_shifts": s.shifts,
                         "dp_infeasible_steps": int(s.infeasible_steps.size),
                         "schedule_shifts": rb.shifts, "schedule_infeasible_steps": int(rb.infeasible_steps.size)})
        out = {"vehicle": veh.name, "status": "ok" if all(r["status"] == "ok" for r in rows) else "infeasible",
               "cycles": rows, "schedule": sch.summary(), "elapsed_ms": round((time.perf_counter() - t0) * 1000, 1)}
        if out_file is not None:
            from ..control.calibration import from_schedule, write_calibration
            write_calibration(from_schedule(sch, veh.name, name=f"{veh.name}-dp-schedule",
                                            description=f"extracted by tractive schedule from the DP on {', '.join(cyc)}"),
                              out_file)
            out["calibration_file"] = str(out_file)
        if d is not None:
            plot_schedule(sols, sch, d / "schedule.png")
            write_frame_csv(sch.to_dataframe(), d / "schedule.csv")
            out["report"] = str(report)
        if json_out:
            sys.stdout.write(dumps_json(out) + "\n")
            return
        from rich.console import Console
        from rich.table import Table
        con = Console()
        df = sch.to_dataframe()
        t = Table("shift", *[c.replace("pedal_", "").replace("_mph", " %") for c in df.columns[2:]],
                  title=f"{veh.name}: schedule from the DP on {', '.join(cyc)} (vehicle speed, mph, by pedal)")
        for r in df.itertuples(index=False):
            t.add_row(r.shift, *(f"{x:.1f}" for x in r[2:]))
        con.print(t)
        if sch.lock_on_mph:
            con.print("lock-up above: " + ", ".join(f"gear {g} {v:.1f} mph" for g, v in sch.lock_on_mph.items()))
        t2 = Table("cycle", "DP mpg", "schedule mpg", "gap", "DP shifts", "schedule shifts", "schedule infeasible s")
        for r in rows:
            if r["status"] != "ok":
                t2.add_row(r["cycle"], "infeasible" if r["dp_infeasible_steps"] else f"{r['dp_mpg']:.2f}",
                           "infeasible", "-", str(r["dp_shifts"]), str(r["schedule_shifts"]),
                           str(r["schedule_infeasible_steps"]))
                continue
            t2.add_row(r["cycle"], f"{r['dp_mpg']:.2f}", f"{r['schedule_mpg']:.2f}", "-" if r["gap_pct"] is None else f"{r['gap_pct']:+.1f} %",
                       str(r["dp_shifts"]), str(r["schedule_shifts"]), str(r["schedule_infeasible_steps"]))
        con.print(t2)
        con.print("(the DP minimises fuel plus busyness penalties under MESAU; a schedule that cannot follow "
                  "the trace at some steps is not comparable there)")
        if out_file is not None:
            con.print(f"calibration written to {out_file}")
        if report is not None:
            con.print(f"report written to {report}/schedule.png")


def _register_pedal(app: typer.Typer) -> None:
    @app.command("pedal")
    def pedal_cmd(
        vehicle: str = typer.Option(..., "--vehicle", "-v", help="built-in vehicle name or TOML path"),
        speeds: str = typer.Option("25:85:10", "--speeds", help="cruise speeds, mph (start:stop:step or list)"),
        pedal_zone: str = typer.Option("10,40", "--pedal-zone", help="pedal band (%) the cruise speeds span"),
        json_out: bool = typer.Option(False, "--json", help="print one JSON object"),
        report: Optional[Path] = typer.Option(None, "--report", help="write pedal.png and pedal.csv here"),
    ):
        """Cruise torque demand and a pedal curve for the driving zone (section 5.4)."""
        from ..api import as_vehicle
        from ..ranges import parse_values
        from ..report.output import prepare_report_dir
        from ..studies.pedal import cruise_points, pedal_curve, plot_pedal, zone_gain
        from ..report.output import write_frame_csv
        from ..validate import dumps_json, number
        sp = parse_values(speeds, "speeds", what="cruise speeds", limit=50)
        for v in sp:
            number(v, "speeds", lo=1.0, hi=200.0, unit="mph", what="cruise speed")
        zone = parse_values(pedal_zone, "pedal-zone", what="pedal values", limit=2)
        if len(zone) != 2 or not 0 < zone[0] < zone[1] < 100:
            raise InputError(f"expected two pedal values 0 < low < high < 100, found {pedal_zone!r}", field="pedal-zone")
        d = prepare_report_dir(report, ["pedal.png", "pedal.csv"]) if report is not None else None
        veh = as_vehicle(vehicle)
        cruise = cruise_points(veh, sp)
        curve = pedal_curve(cruise, tuple(zone))
        gain = zone_gain(curve, tuple(zone))
        n_bad = int((~cruise.feasible).sum())
        out = {"vehicle": veh.name, "status": "ok" if n_bad == 0 else "infeasible", "infeasible_speeds": n_bad,
               "cruise": cruise.to_dict(orient="records"),
               "pedal_curve": curve.to_dict(orient="records"), "zone_gain_per_pct": round(gain, 5)}
        if d is not None:
            plot_pedal(veh, cruise[cruise.feasible], curve, d / "pedal.png")
            write_frame_csv(cruise, d / "pedal.csv")
            out["report"] = str(report)
        if json_out:
            sys.stdout.write(dumps_json(out) + "\n")
            return
        from rich.console import Console
        from rich.table import Table
        t = Table("mph", "gear", "converter", "rpm", "torque N m", "fraction", "MAP kPa",
                  title=f"{veh.name}: optimal steady cruise (level road)")
        for r in cruise.itertuples():
            if not r.feasible:
                t.add_row(f"{r.speed_mph:g}", "[red]infeasible[/]", "-", "-", "-", "-", "-")
                continue
            t.add_row(f"{r.speed_mph:g}", str(r.gear), r.converter, f"{r.engine_speed_rpm:.0f}",
                      f"{r.engine_torque_nm:.0f}", f"{r.torque_fraction:.2f}", f"{r.map_kpa:.0f}")
        con = Console()
        con.print(t)
        con.print("pedal curve (pedal % -> torque fraction): " + ", ".join(
            f"{p:.0f}:{f:.2f}" for p, f in zip(curve.pedal_pct[::2], curve.torque_fraction[::2])))
        con.print(f"gain in the driving zone {zone[0]:g}-{zone[1]:g} % pedal: {gain:.4f} per % pedal")


def _register_criteria(app: typer.Typer) -> None:
    @app.command("criteria")
    def criteria_cmd(
        vehicle: str = typer.Option(..., "--vehicle", "-v", help="built-in vehicle name or TOML path"),
        speed_mph: float = typer.Option(65.0, "--speed-mph", help="cruise speed"),
        grades: str = typer.Option("0:3:1", "--grades-pct", help="grades in percent (start:stop:step or list)"),
        json_out: bool = typer.Option(False, "--json", help="print one JSON object"),
        report: Optional[Path] = typer.Option(None, "--report", help="write criteria.png and criteria.csv here"),
    ):
        """Engine torque and speed needed to hold a speed over grades, per gear and converter mode (7.1)."""
        from ..api import as_vehicle
        from ..ranges import parse_values
        from ..report.output import prepare_report_dir
        from ..report.output import write_frame_csv
        from ..studies.criteria import plot_requirements, steady_state_requirements
        from ..validate import dumps_json
        if not 1.0 <= speed_mph <= 150.0:
            raise InputError(f"speed must be 1..150 mph, found {speed_mph:g}", field="speed-mph")
        g = parse_values(grades, "grades-pct", what="grades", limit=31, positive=False)
        if any(abs(x) > 30 for x in g):
            raise InputError("grades must be within +/-30 %", field="grades-pct")
        d = prepare_report_dir(report, ["criteria.png", "criteria.csv"]) if report is not None else None
        veh = as_vehicle(vehicle)
        req = steady_state_requirements(veh, speed_mph, g)
        n_bad = int((req.feasible != "ok").sum())
        held = req[req.feasible == "ok"].grade_pct.unique()
        lost = [float(x) for x in g if x not in held]           # grades no state can hold
        out = {"vehicle": veh.name, "speed_mph": speed_mph, "status": "infeasible" if lost else "ok",
               "infeasible_rows": n_bad, "rows_total": int(len(req)), "grades_no_state_holds_pct": lost,
               "rows": req.to_dict(orient="records")}
        if d is not None:
            plot_requirements(veh, req, d / "criteria.png")
            write_frame_csv(req, d / "criteria.csv")
            out["report"] = str(report)
        if json_out:
            sys.stdout.write(dumps_json(out) + "\n")
            return
        from rich.console import Console
        from rich.table import Table
        piv = req.pivot_table(index=["gear", "converter"], columns="grade_pct", values="mpg", aggfunc="first",
                              dropna=False)
        piv = piv.reindex(sorted(piv.index, key=lambda gc: (gc[0], gc[1] == "locked")))
        t = Table("gear", *[f"{c:g} % mpg" for c in piv.columns],
                  title=f"{veh.name}: steady {speed_mph:g} mph fuel economy by fixed state (cf. Table 7-1)")
        for (gear, conv), row in piv.iterrows():
            t.add_row(f"{gear} {conv}", *(f"{v:.2f}" if v is not None and v == v else "-" for v in row))
        con = Console()
        con.print(t)
        if n_bad:
            con.print(f"[red]-[/] marks {n_bad} of {len(req)} states that cannot hold {speed_mph:g} mph"
                      + (f"; [bold red]no state holds it[/] at {', '.join(f'{x:g} %' for x in lost)}" if lost else ""))
        worst = req[(req.converter == "locked") & (req.feasible == "ok")].sort_values("torque_margin_nm").head(3)
        for r in worst.itertuples():
            con.print(f"tightest lock-up margin: gear {r.gear} at {r.grade_pct:g} %: needs {r.engine_torque_nm:.0f} N m "
                      f"at {r.engine_speed_rpm:.0f} rpm of {r.full_load_torque_nm:.0f} available ({r.feasible})")


def _register_compare(app: typer.Typer) -> None:
    @app.command("compare")
    def compare_cmd(
        vehicles: list[str] = typer.Option(..., "--vehicle", "-v", help="two or more vehicles (names or TOML paths)"),
        cycles: str = typer.Option("udds,hwfet", "--cycles", help="comma-separated cycles"),
        json_out: bool = typer.Option(False, "--json", help="print one JSON object"),
    ):
        """Hardware A/B: each vehicle at its own DP-optimal control, against the first (section 7.2)."""
        from .. import api
        from ..validate import dumps_json
        if len(vehicles) < 2:
            raise InputError("give at least two --vehicle options to compare", field="vehicle")
        cyc = [c.strip() for c in cycles.split(",") if c.strip()]
        if not cyc:
            raise InputError("name at least one cycle", field="cycles")
        vehs = [api.as_vehicle(v) for v in vehicles]
        rows = []
        for v in vehs:
            row = {"vehicle": v.name, "source": v.source}
            for c in cyc:
                sol = api.optimize(v, c)
                row[f"{c}_mpg"] = round(sol.mpg, 3)
                row[f"{c}_infeasible_steps"] = int(sol.infeasible_steps.size)
            row["status"] = "ok" if all(row[f"{c}_infeasible_steps"] == 0 for c in cyc) else "infeasible"
            if "udds" in cyc and "hwfet" in cyc:
                from ..forward.tradeoff import combined_mpg
                row["combined_mpg"] = round(float(combined_mpg(row["udds_mpg"], row["hwfet_mpg"])), 3)
            rows.append(row)
        keys = [f"{c}_mpg" for c in cyc] + (["combined_mpg"] if "combined_mpg" in rows[0] else [])
        for r in rows[1:]:
            for k in keys:
                r[f"{k}_delta"] = round(r[k] - rows[0][k], 3)
        if json_out:
            sys.stdout.write(dumps_json({"baseline": rows[0]["vehicle"],
                                         "status": "ok" if all(r["status"] == "ok" for r in rows) else "infeasible",
                                         "rows": rows}) + "\n")
            return
        from rich.console import Console
        from rich.table import Table
        t = Table("vehicle", *[_short(k) for k in keys], title="each at its DP-optimal shift and lock-up strategy")
        for i, r in enumerate(rows):
            cells = [f"{r[k]:.2f}" + ("" if i == 0 else f" ({r[k + '_delta']:+.2f})") for k in keys]
            bad = [c for c in cyc if r[f"{c}_infeasible_steps"]]
            cells = [("[red]infeasible[/] " + x) if any(k.startswith(c) or k == "combined_mpg" for c in bad) else x
                     for k, x in zip(keys, cells)]
            t.add_row(r["vehicle"] if r["source"] is None or r["source"].endswith(r["vehicle"] + ".toml")
                      else f"{r['vehicle']} ({r['source']})", *cells)
        Console().print(t)


def _short(column: str) -> str:
    """Column label: a short name, or the last path component (with its parent when generic)."""
    if column in _LABELS:
        return _LABELS[column]
    parts = column.split(".")
    if len(parts) > 1 and parts[-1] in ("ratio", "efficiency", "inertia_kg_m2", "ratios"):
        return ".".join(parts[-2:])
    return parts[-1]
