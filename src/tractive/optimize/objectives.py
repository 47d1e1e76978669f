"""Objectives beyond fuel: engine-out emissions and torque reserve, and the weighted DP over them.

Chapter 8 of the dissertation asks for emissions and drivability as objectives. Every
objective here is a per-step amount aligned with the :class:`StateTable` (T x S, like
``fuel_g_per_s * step_s``), so the generic solver only ever sees one combined cost array:

* ``fuel``: fuel mass per step [g] (the reverse model's fuel flow x step length);
* ``nox``, ``co``, ``hc``: engine-out mass per step [g] = emission index [g per kg fuel]
  x fuel [kg]. The emission index is looked up over normalised engine speed
  n = (N - N_idle) / (N_max - N_idle) and load l = torque / full-load torque, so a map
  measured on one engine gives plausible shapes for another of the same technology.
  :func:`saturn_map` reads the measured Saturn 1.9 L maps (NREL ADVISOR data set);
  :func:`generated_map` is an analytic stand-in (documented below) when no map is given;
* ``reserve``: torque-reserve deficit [s]: the share of the wanted reserve r_min of
  available torque that is missing, (r_min - (1 - torque_fraction)) / r_min clipped to
  0..1, times the step length. A drivability term: 1 s means one second with no reserve.

:func:`solve_weighted` minimises sum_i w_i ref_fuel / ref_i * amount_i (each objective
scaled by its total along the fuel-optimal path, so weights are comparable), in fuel-gram
equivalents; the busyness penalty (eq. 4-29) is then a percent of that combined step cost.
With weights (fuel = 1, others 0) it is exactly the fuel DP of :func:`tractive.optimize.solve`.
:func:`pareto_front` sweeps the weights and marks the non-dominated points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..reverse.table import OK, StateTable
from .result import Fuel, Solution
from .rules import HARD_PENALTY_G, Rules, compile_graph, entry_conditions, state_conditions
from .solver import solve_arrays

OBJECTIVES = ("fuel", "nox", "co", "hc", "reserve")
UNITS = {"fuel": "g", "nox": "g", "co": "g", "hc": "g", "reserve": "s"}
SPECIES = ("nox", "co", "hc")
DEFAULT_RESERVE = 0.2          # wanted reserve: 20 % of the available torque range
TIE_BREAK = 1e-6               # fuel weight that breaks ties when fuel itself has weight 0


@dataclass(frozen=True)
class EmissionIndexMap:
    """Emission index [g per kg fuel] of each species on a regular grid of normalised
    engine speed (0 idle .. 1 maximum) x load (0 .. 1 of full-load torque)."""

    source: str
    speed_norm: np.ndarray          # (N,)
    load_norm: np.ndarray           # (L,)
    ei_g_per_kg: dict               # species -> (N, L)

    def index(self, species: str, speed_norm, load_norm) -> np.ndarray:
        from ..vehicle.interp import bilinear
        return bilinear(np.clip(speed_norm, 0.0, 1.0), np.clip(load_norm, 0.0, 1.0),
                        self.speed_norm, self.load_norm, self.ei_g_per_kg[species])


def generated_map(n: int = 21) -> EmissionIndexMap:
    """Analytic emission-index shapes of a stoichiometric gasoline engine (an assumption, not data).

    NOx rises with load (burned-gas temperature) and somewhat with speed, and falls where
    the engine enriches near full load; CO is the stoichiometric level plus the
    enrichment jump near full load; HC is higher at light load (quench, cold walls).
    Magnitudes are set by eye to the Saturn 1.9 L map's (about 30 g/kg NOx at high load,
    85 g/kg CO, 8 g/kg HC; 670 g/kg CO when enriched).
    """
    s = np.linspace(0.0, 1.0, n)
    ld = np.linspace(0.0, 1.0, n)
    S, L = np.meshgrid(s, ld, indexing="ij")
    rich = np.clip((L - 0.9) / 0.1, 0.0, 1.0)
    nox = 30.0 * np.sqrt(L) * (0.6 + 0.4 * S) * (1.0 - 0.3 * rich)
    co = 85.0 + 580.0 * rich
    hc = 8.0 + 12.0 * (1.0 - L) ** 2
    return EmissionIndexMap("generated (analytic shapes)", s, ld, {"nox": nox, "co": co, "hc": hc})


def saturn_map(path: str | Path, n: int = 21) -> EmissionIndexMap:
    """Emission indices from a measured (speed x torque) emissions map with a full-load curve.

    ``path`` is the map CSV (columns speed_rpm, torque_nm, fuel_g_per_s, co_g_per_s,
    hc_g_per_s, nox_g_per_s, on a rectilinear grid); the full-load curve is
    ``<stem>-full-load.csv`` beside it (speed_rpm, max_torque_nm). Idle and maximum speed
    are the map's lowest and highest speeds.
    """
    import pandas as pd
    p = Path(path)
    fl_path = p.with_name(p.stem + "-full-load.csv")
    for f in (p, fl_path):
        if not f.is_file():
            raise InputError("emissions map file not found", file=str(f))
    try:
        m = pd.read_csv(p)
        fl = pd.read_csv(fl_path).sort_values("speed_rpm")
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read emissions map: {exc}", file=str(p)) from None
    need = ["speed_rpm", "torque_nm", "fuel_g_per_s"] + [f"{s}_g_per_s" for s in SPECIES]
    for c in need:
        if c not in m.columns:
            raise InputError(f"missing column; expected {', '.join(need)}", file=str(p), field=c)
    for c in ("speed_rpm", "max_torque_nm"):
        if c not in fl.columns:
            raise InputError("missing column; expected speed_rpm, max_torque_nm", file=str(fl_path), field=c)
    sp = np.sort(m.speed_rpm.unique()).astype(float)
    tq = np.sort(m.torque_nm.unique()).astype(float)
    if sp.size < 2 or tq.size < 2 or len(m) != sp.size * tq.size:
        raise InputError(f"expected a full rectilinear speed x torque grid, found {len(m)} rows for "
                         f"{sp.size} speeds x {tq.size} torques", file=str(p))
    m = m.sort_values(["speed_rpm", "torque_nm"])
    fuel = m.fuel_g_per_s.to_numpy(float).reshape(sp.size, tq.size)
    if not np.all(np.isfinite(fuel)) or np.any(fuel <= 0):
        raise InputError("fuel flow must be positive everywhere", file=str(p), field="fuel_g_per_s")
    from ..vehicle.interp import bilinear
    s = np.linspace(0.0, 1.0, n)
    ld = np.linspace(0.0, 1.0, n)
    rpm = sp[0] + s * (sp[-1] - sp[0])
    full = np.interp(rpm, fl.speed_rpm.to_numpy(float), fl.max_torque_nm.to_numpy(float))
    R, T = np.meshgrid(rpm, ld, indexing="ij")
    T = T * full[:, None]
    ei = {}
    for spc in SPECIES:
        g = m[f"{spc}_g_per_s"].to_numpy(float).reshape(sp.size, tq.size)
        if not np.all(np.isfinite(g)) or np.any(g < 0):
            raise InputError("emissions must be finite and >= 0", file=str(p), field=f"{spc}_g_per_s")
        ei[spc] = bilinear(R, T, sp, tq, g / fuel * 1000.0)
    return EmissionIndexMap(f"measured map {p.name} (normalised speed and load)", s, ld, ei)


def load_emissions_map(path: str | Path | None) -> EmissionIndexMap:
    return generated_map() if path is None else saturn_map(path)


def objective_amounts(table: StateTable, idle_rpm: float, max_rpm: float, emap: EmissionIndexMap | None = None,
                      reserve_min: float = DEFAULT_RESERVE, names=OBJECTIVES) -> dict[str, np.ndarray]:
    """Per-step amount of each objective, (T, S) arrays aligned with the table."""
    if not 0.0 < reserve_min < 1.0:
        raise InputError(f"torque reserve must be within (0, 1), found {reserve_min:g}", field="reserve")
    emap = emap or generated_map()
    dt = table.step_s[:, None]
    fuel_g = table.fuel_g_per_s * dt
    out: dict[str, np.ndarray] = {}
    if any(n in SPECIES for n in names):
        speed_norm = (table.engine_speed_rpm - idle_rpm) / max(max_rpm - idle_rpm, 1.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            load = np.where(table.full_load_torque_nm > 0, table.engine_torque_nm / table.full_load_torque_nm, 0.0)
        load = np.nan_to_num(load, nan=0.0)
    for name in names:
        if name == "fuel":
            out[name] = fuel_g
        elif name in SPECIES:
            out[name] = emap.index(name, speed_norm, load) * fuel_g / 1000.0      # eq.: EI [g/kg] x fuel [kg]
        elif name == "reserve":
            frac = np.nan_to_num(table.torque_fraction, nan=1.0)
            out[name] = np.clip((reserve_min - (1.0 - frac)) / reserve_min, 0.0, 1.0) * dt
        else:
            raise InputError(f"unknown objective {name!r}; choose from {', '.join(OBJECTIVES)}", field="objectives")
    return out


def parse_objectives(text: str) -> tuple[str, ...]:
    names = tuple(x.strip().lower() for x in text.split(",") if x.strip())
    bad = [n for n in names if n not in OBJECTIVES]
    if bad:
        raise InputError(f"unknown objective {bad[0]!r}; choose from {', '.join(OBJECTIVES)}", field="objectives")
    if len(names) < 2 or len(set(names)) != len(names):
        raise InputError(f"name two or more different objectives, found {text!r}", field="objectives")
    return names


def parse_weights(text: str | None, k: int) -> list[np.ndarray]:
    """Weight points: for two objectives each value w gives (1 - w, w); for more, each point is
    a '/'-separated vector ('0.6/0.2/0.2'); points are comma-separated. Default: an even sweep."""
    if text is None:
        if k == 2:
            return [np.array([1.0 - w, w]) for w in np.round(np.linspace(0.0, 1.0, 11), 3)]
        pts = [np.eye(k)[i] for i in range(k)]
        pts.append(np.full(k, 1.0 / k))
        pts += [(np.eye(k)[0] + np.eye(k)[i]) / 2 for i in range(1, k)]
        return pts
    points = []
    for item in (x.strip() for x in text.split(",") if x.strip()):
        try:
            vals = [float(v) for v in item.split("/")]
        except ValueError:
            raise InputError(f"weight {item!r} is not a number", field="weights") from None
        if len(vals) == 1 and k == 2:
            vals = [1.0 - vals[0], vals[0]]
        if len(vals) != k:
            raise InputError(f"weight point {item!r} has {len(vals)} values for {k} objectives", field="weights")
        w = np.array(vals)
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise InputError(f"weights must be >= 0 and not all 0, found {item!r}", field="weights")
        points.append(w / w.sum())
    if not points:
        raise InputError("give at least one weight point", field="weights")
    return points


def solve_weighted(table: StateTable, rules: Rules, amounts: dict[str, np.ndarray], weights: dict[str, float],
                   scale: dict[str, float] | None = None, fuel: Fuel | None = None) -> Solution:
    """DP minimising sum_i weights[i] * scale[i] * amounts[i] plus the rules' penalties.

    The generic solver is unchanged: it gets the combined cost array, and the same array
    (without penalties) as the base of the busyness percent. Weights (fuel: 1) give exactly
    the cost array of :func:`tractive.optimize.solve`.
    """
    t0 = time.perf_counter()
    r = rules.resolved(table)
    graph = compile_graph(table.states, r)
    reason, hard = state_conditions(table, r)
    scale = scale or {}
    combined = None
    for name, w in weights.items():
        if w == 0.0:
            continue
        term = amounts[name] if (w == 1.0 and scale.get(name, 1.0) == 1.0) else w * scale.get(name, 1.0) * amounts[name]
        combined = term if combined is None else combined + term
    if combined is None:
        raise InputError("all weights are zero", field="weights")
    if weights.get("fuel", 0.0) == 0.0:
        combined = combined + TIE_BREAK * amounts["fuel"]     # ties (e.g. zero deficit) go to less fuel
    cost = combined + np.where(reason != OK, r.infeasible_penalty_g, 0.0) + np.where(hard, HARD_PENALTY_G, 0.0)
    cost = np.ascontiguousarray(cost)
    rpm = table.mesau_check_rpm
    objective, path = solve_arrays(cost, np.ascontiguousarray(combined), rpm, graph,
                                   r.beta_grams, r.beta_fraction, r.mesau_rpm, entry_conditions(table, r, reason))
    chosen = cost[np.arange(path.size), path]
    if np.any(chosen >= HARD_PENALTY_G):
        k = int(np.argmax(chosen >= HARD_PENALTY_G))
        raise InputError(f"the rule set leaves no allowed state at t = {table.time_s[k]:g} s", field="rules")
    sol = Solution(table, r, path.astype(np.int64), objective, reason[np.arange(path.size), path], fuel or Fuel())
    sol.elapsed_ms = (time.perf_counter() - t0) * 1000.0
    return sol


def path_totals(amounts: dict[str, np.ndarray], path: np.ndarray) -> dict[str, float]:
    idx = np.arange(path.size)
    return {k: float(a[idx, path].sum()) for k, a in amounts.items()}


def dp_totals(amounts: dict[str, np.ndarray], solution: Solution) -> dict[str, float]:
    """Each objective's total *with its share of the busyness penalty*: the DP's cost is
    sum_i w_i s_i (amount_i + beta% x amount_i at every penalised departure) (eq. 4-29), so these
    are the quantities the weighted sum trades exactly (the front is monotone in them)."""
    r = solution.rules
    graph = compile_graph(solution.table.states, r)
    path = solution.path
    flag = np.zeros((graph.n_states, graph.n_states), dtype=np.int64)
    src = np.repeat(np.arange(graph.n_states), np.diff(graph.ptr))
    flag[src, graph.succ] = graph.flags
    penalised = np.zeros(path.size, dtype=bool)
    penalised[:-1] = (flag[path[:-1], path[1:]] & 1) != 0
    idx = np.arange(path.size)
    return {k: float(a[idx, path].sum() + r.beta_fraction * a[idx, path][penalised].sum())
            for k, a in amounts.items()}


@dataclass
class ParetoPoint:
    weights: dict[str, float]
    totals: dict[str, float]          # raw totals along the path
    dp_totals: dict[str, float]       # with each objective's share of the busyness penalty
    solution: Solution
    pareto: bool = True

    def summary(self) -> dict:
        s = self.solution
        out = {"weights": {k: round(v, 4) for k, v in self.weights.items()}}
        out.update({f"{k}_{UNITS[k]}": round(v, 4) for k, v in self.totals.items()})
        out.update({f"{k}_with_busyness_{UNITS[k]}": round(v, 4) for k, v in self.dp_totals.items()})
        infeasible = int(s.infeasible_steps.size)
        out.update({"mpg": round(s.mpg, 3), "shifts": s.shifts, "lockup_events": s.lockup_events,
                    "infeasible_steps": infeasible, "pareto": self.pareto,
                    "status": "ok" if infeasible == 0 else "infeasible"})
        return out


@dataclass
class ParetoFront:
    objectives: tuple[str, ...]
    points: list[ParetoPoint]
    emissions_source: str
    scale: dict[str, float] = field(default_factory=dict)

    def to_dataframe(self):
        import pandas as pd
        rows = []
        for i, p in enumerate(self.points):
            s = p.summary()
            row = {"point": i}
            row.update({f"w_{k}": v for k, v in s.pop("weights").items()})
            row.update(s)
            rows.append(row)
        return pd.DataFrame(rows)

    def controls_dataframe(self):
        """The control (state label per step) that achieves each point, one column per point."""
        import pandas as pd
        t = self.points[0].solution.table
        labels = np.asarray(t.states.labels())
        cols = {"time_s": t.time_s, "speed_mph": t.speed_mps / 0.44704}
        for i, p in enumerate(self.points):
            cols[f"point_{i}"] = labels[p.solution.path]
        return pd.DataFrame(cols)

    def plot(self, path) -> None:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..report.output import save_figure
        a, b = self.objectives[0], self.objectives[1]
        x = np.array([p.dp_totals[a] for p in self.points])
        y = np.array([p.dp_totals[b] for p in self.points])
        xr = np.array([p.totals[a] for p in self.points])
        yr = np.array([p.totals[b] for p in self.points])
        front = np.array([p.pareto for p in self.points])
        fig, ax = plt.subplots(figsize=(7, 5))
        order = np.argsort(x[front])
        ax.plot(x[front][order], y[front][order], "-o", color="tab:blue",
                label="front (each objective with its busyness share)")
        if (~front).any():
            ax.plot(x[~front], y[~front], "x", color="tab:gray", label="dominated")
        ax.plot(xr, yr, ".", color="tab:orange", label="raw totals")
        for p, xi, yi in zip(self.points, x, y):
            ax.annotate(f"{p.weights[b]:.2f}", (xi, yi), textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.set_xlabel(f"{a} ({UNITS[a]})")
        ax.set_ylabel(f"{b} ({UNITS[b]})")
        ax.set_title(f"{a} against {b} (labels: weight of {b})")
        ax.legend(fontsize=8)
        save_figure(fig, path, (ax,))


def mark_nondominated(points: list[ParetoPoint], names, rtol: float = 1e-9) -> None:
    """Flag each point dominated or not in the quantities the DP traded (:func:`dp_totals`)."""
    vals = np.array([[p.dp_totals[n] for n in names] for p in points])
    tol = rtol * np.maximum(np.abs(vals).max(axis=0), 1e-12)
    for i, p in enumerate(points):
        le = np.all(vals <= vals[i] + tol, axis=1)
        lt = np.any(vals < vals[i] - tol, axis=1)
        p.pareto = not np.any(le & lt)


def pareto_front(table: StateTable, rules: Rules, objectives, weight_points, idle_rpm: float, max_rpm: float,
                 emap: EmissionIndexMap | None = None, reserve_min: float = DEFAULT_RESERVE,
                 fuel: Fuel | None = None) -> ParetoFront:
    """Weighted-sum sweep over ``weight_points`` (vectors over ``objectives``)."""
    emap = emap or generated_map()
    names = tuple(objectives)
    amounts = objective_amounts(table, idle_rpm, max_rpm, emap, reserve_min,
                                names=tuple(dict.fromkeys(("fuel",) + names)))
    ref_sol = solve_weighted(table, rules, amounts, {"fuel": 1.0}, fuel=fuel)
    ref = path_totals(amounts, ref_sol.path)
    scale = {n: (ref["fuel"] / ref[n] if ref[n] > 0 else 1.0) for n in names}
    points = []
    for w in weight_points:
        wd = {n: float(x) for n, x in zip(names, w)}
        sol = solve_weighted(table, rules, amounts, wd, scale, fuel)
        keep = tuple(dict.fromkeys(("fuel",) + names))
        tot, dpt = path_totals(amounts, sol.path), dp_totals(amounts, sol)
        points.append(ParetoPoint(wd, {n: tot[n] for n in keep}, {n: dpt[n] for n in keep}, sol))
    mark_nondominated(points, names)
    return ParetoFront(names, points, emap.source, scale)
