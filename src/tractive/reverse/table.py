"""StateTable: the contract between the reverse physics and the optimizer."""

from __future__ import annotations

from typing import TYPE_CHECKING

from dataclasses import dataclass

import numpy as np

if TYPE_CHECKING:   # pandas is imported where a frame is made, off the start-up path
    import pandas as pd

from .states import StateSpace

# feasibility reasons (int8); 0 is feasible
OK = 0
BELOW_IDLE = 1
ABOVE_MAX_SPEED = 2
ABOVE_FULL_LOAD = 3
NOT_ENABLED = 4     # set by the rules (converter mode not enabled at this turbine speed/gear)
REASONS = {OK: "ok", BELOW_IDLE: "below idle", ABOVE_MAX_SPEED: "above maximum engine speed",
           ABOVE_FULL_LOAD: "above full-load torque", NOT_ENABLED: "mode not enabled"}


@dataclass
class StateTable:
    """What every state needs at every time step. Arrays are (T, S) unless noted.

    ``reason`` holds the physical feasibility (0 ok) from the reverse model; drivability
    enable conditions are applied later by the rules.

    Row k is the step (t_{k-1}, t_k] (:mod:`tractive.timestep`): ``speed_mps`` and ``grade``
    are the trace at t_k, ``mean_speed_mps`` the step mean; every speed, torque, power and
    fuel flow of the states is the step's (operating point at the step mean, powers the
    step's exact mean); ``engine_speed_end_rpm`` is each state's engine speed at t_k, from
    which the engine-inertia term is taken. ``standstill``: at rest at both ends of the step.
    """

    cycle_name: str
    states: StateSpace
    time_s: np.ndarray             # (T,)
    dt_s: np.ndarray               # (T,)
    speed_mps: np.ndarray          # (T,)
    grade: np.ndarray              # (T,)
    wheel_force_n: np.ndarray      # (T,)
    wheel_power_w: np.ndarray      # (T,)
    standstill: np.ndarray         # (T,) bool
    fuel_g_per_s: np.ndarray
    engine_speed_rpm: np.ndarray
    engine_torque_nm: np.ndarray   # brake torque actually produced (closed-throttle clamped)
    required_torque_nm: np.ndarray # brake torque required to follow the trace
    turbine_speed_rpm: np.ndarray
    turbine_torque_nm: np.ndarray
    torque_fraction: np.ndarray    # (tau - tau_closed) / (tau_max - tau_closed), pedal-like
    brake_power_w: np.ndarray      # friction brake power needed in this state (>= 0)
    reason: np.ndarray             # int8
    full_load_torque_nm: np.ndarray
    min_map_kpa: float = 25.0
    # converter clutch hardware defaults (from the vehicle), used by the rules
    lock_gears: tuple[int, ...] = ()
    slip_gears: tuple[int, ...] = ()
    lock_enable_turbine_rpm: float = 0.0
    slip_enable_turbine_rpm: float = 0.0
    lock_to_lock_upshift: bool = False
    deactivation_min_dwell_s: float = 0.0          # from the vehicle's deactivation window
    vehicle_name: str = ""
    cylinder_window_ok: np.ndarray | None = None   # (T, S) deactivated states inside the hardware window
    mean_speed_mps: np.ndarray | None = None       # (T,) step-mean vehicle speed
    engine_speed_end_rpm: np.ndarray | None = None # (T, S) engine speed at t_k in each state
    clutch_slip_power_w: np.ndarray | None = None  # (T, S) DCT clutch slip loss (launch + overlap)
    launch_slip_power_w: np.ndarray | None = None  # (T, S) the part of it that is launch slip
    mesau_speed_rpm: np.ndarray | None = None      # (T, S) speed MESAU is checked on (None: engine speed)
    launch_phase: np.ndarray | None = None         # (T,) moving steps of a launch (None: the step from rest)

    def __post_init__(self):
        if self.mean_speed_mps is None:
            v = np.asarray(self.speed_mps, float)
            self.mean_speed_mps = 0.5 * (v + np.r_[v[:1], v[:-1]])

    @property
    def n_steps(self) -> int:
        return self.time_s.size

    @property
    def n_states(self) -> int:
        return self.states.n_states

    @property
    def mesau_check_rpm(self) -> np.ndarray:
        """(T, S) the speed MESAU is checked on: a DCT's clutch speed, otherwise engine speed."""
        return self.engine_speed_rpm if self.mesau_speed_rpm is None else self.mesau_speed_rpm

    @property
    def feasible(self) -> np.ndarray:
        return self.reason == OK

    @property
    def step_s(self) -> np.ndarray:
        """Integration weight of each step: step k stands for the interval (t_{k-1}, t_k]
        (:mod:`tractive.timestep`), so the first sample carries no time."""
        w = self.dt_s.copy()
        w[0] = 0.0
        return w

    @property
    def distance_m(self) -> float:
        """Distance of the linear trace: step-mean speed times step length (exact)."""
        return float(np.sum(self.mean_speed_mps * self.step_s))

    def positive_wheel_energy_j(self) -> float:
        return float(np.sum(np.maximum(self.wheel_power_w, 0.0) * self.step_s))

    def state_share(self) -> pd.DataFrame:
        """Share of (moving) steps each state can serve."""
        moving = ~self.standstill
        share = self.feasible[moving].mean(axis=0) if moving.any() else np.ones(self.n_states)
        import pandas as pd
        return pd.DataFrame({"state": self.states.labels(), "feasible_share": share})

    def state_frame(self, s: int) -> pd.DataFrame:
        """Everything about one state over time."""
        import pandas as pd
        return pd.DataFrame({
            "time_s": self.time_s, "speed_mps": self.speed_mps,
            "fuel_g_per_s": self.fuel_g_per_s[:, s], "engine_speed_rpm": self.engine_speed_rpm[:, s],
            "engine_torque_nm": self.engine_torque_nm[:, s], "turbine_speed_rpm": self.turbine_speed_rpm[:, s],
            "torque_fraction": self.torque_fraction[:, s], "brake_power_w": self.brake_power_w[:, s],
            "reason": [REASONS[int(r)] for r in self.reason[:, s]],
        })


def hardware_fields(vehicle) -> dict:
    """The StateTable fields that carry the vehicle's clutch hardware defaults to the rules
    (converter enable gears and speeds, lock-to-lock upshifts, deactivation dwell)."""
    conv = vehicle.converter
    return dict(
        lock_gears=tuple(conv.lock_gears) if conv else (),
        slip_gears=tuple(conv.slip_gears) if conv else (),
        lock_enable_turbine_rpm=conv.lock_enable_turbine_rpm if conv else 0.0,
        slip_enable_turbine_rpm=conv.slip_enable_turbine_rpm if conv else 0.0,
        # a dual clutch's every shift passes through its overlap (clutch-slip) state
        lock_to_lock_upshift=bool(conv.lock_to_lock_upshift) if conv else getattr(vehicle, "clutch", None) is None,
        deactivation_min_dwell_s=vehicle.deactivation.min_dwell_s if vehicle.deactivation else 0.0,
        vehicle_name=vehicle.name)
