"""Generic discrete dynamic-programming solver over a transition graph (eqs. 4-24 to 4-29).

The kernel knows nothing of gears or converters: it sees costs (T x S), a graph in CSR
form with edge flags, and two time-dependent edge terms - the busyness penalty on
PENALISED edges (constant grams plus a fraction of the departing state's fuel) and the
MESAU condition on UPSHIFT edges (the destination's engine speed must reach it), and an
entry condition on ENTRY edges (the destination must allow being entered at that step).
"""

from __future__ import annotations

import numpy as np
from ..jit import njit


@njit(cache=True)
def backward_recursion(cost, fuel_g, rpm, ptr, succ, flags, beta_g, beta_frac, mesau_rpm, entry_ok):
    """Cost-to-go J*_k(x) for every step and state, and the optimal successor policy.

    J*_{N-1}(x) = L_{N-1}(x); J*_k(x) = L_k(x) + min_u [J*_{k+1}(x') + beta(u)] (eq. 4-28/4-29).
    Ties keep the first successor in graph order (the state itself, then lowest index).
    """
    n_t, n_s = cost.shape
    j_next = cost[n_t - 1].copy()
    j_cur = np.empty(n_s)
    policy = np.empty((max(n_t - 1, 0), n_s), dtype=np.int32)
    for k in range(n_t - 2, -1, -1):
        for s in range(n_s):
            pen = beta_g + beta_frac * fuel_g[k, s]
            best = np.inf
            arg = -1
            for e in range(ptr[s], ptr[s + 1]):
                s2 = succ[e]
                f = flags[e]
                if (f & 2) != 0 and rpm[k + 1, s2] < mesau_rpm:
                    continue
                if (f & 4) != 0 and not entry_ok[k + 1, s2]:
                    continue
                c = j_next[s2]
                if (f & 1) != 0:
                    c += pen
                if c < best:
                    best = c
                    arg = s2
            j_cur[s] = cost[k, s] + best
            policy[k, s] = arg
        j_next[:] = j_cur
    return j_next, policy


@njit(cache=True)
def forward_path(j0, policy):
    """Optimal state sequence from the best first state (lowest index on ties)."""
    n_t = policy.shape[0] + 1
    path = np.empty(n_t, dtype=np.int32)
    best = 0
    for s in range(j0.size):
        if j0[s] < j0[best]:
            best = s
    path[0] = best
    for k in range(n_t - 1):
        path[k + 1] = policy[k, path[k]]
    return path


def solve_arrays(cost, fuel_g, rpm, graph, beta_g=0.0, beta_frac=0.0, mesau_rpm=0.0, entry_ok=None):
    """Run the DP on raw arrays; returns (optimal total cost, path)."""
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    entry_ok = (np.ones(cost.shape, dtype=np.bool_) if entry_ok is None
                else np.ascontiguousarray(entry_ok, dtype=np.bool_))
    fuel_g = np.ascontiguousarray(fuel_g, dtype=np.float64)
    rpm = np.ascontiguousarray(rpm, dtype=np.float64)
    j0, policy = backward_recursion(cost, fuel_g, rpm, graph.ptr, graph.succ, graph.flags,
                                    float(beta_g), float(beta_frac), float(mesau_rpm), entry_ok)
    path = forward_path(j0, policy)
    return float(j0[path[0]]), path


def path_cost(path, cost, fuel_g, rpm, graph, beta_g=0.0, beta_frac=0.0, mesau_rpm=0.0, entry_ok=None) -> float:
    """Cost of a given path under the same rules (inf if it uses a forbidden edge)."""
    total = float(cost[0, path[0]])
    for k in range(len(path) - 1):
        a, b = int(path[k]), int(path[k + 1])
        for e in range(graph.ptr[a], graph.ptr[a + 1]):
            if graph.succ[e] == b:
                f = int(graph.flags[e])
                if f & 2 and rpm[k + 1, b] < mesau_rpm:
                    return float("inf")
                if f & 4 and entry_ok is not None and not entry_ok[k + 1, b]:
                    return float("inf")
                total += float(cost[k + 1, b])
                if f & 1:
                    total += beta_g + beta_frac * float(fuel_g[k, a])
                break
        else:
            return float("inf")
    return total
