"""Compiled element equations of the forward WOT model (section 7.3, eqs. 7-4 to 7-14).

Pure scalar functions called once per time step by :func:`tractive.forward.integrator.simulate`:
engine tip-in torque (eq. 7-14), the open converter (eqs. 7-7, 7-8) and the engine speed
taken implicitly against it (eqs. 7-10, 7-11), slipping friction clutches, the shift
profile (section 7.3.3.2), road load (eq. 7-5) and the driveline's one-degree-of-freedom
acceleration with every stage's ratio, efficiency and inertia (eqs. 7-12, 7-13).
"""

from __future__ import annotations

import math

import numpy as np
from ..jit import njit

from ..units import RADPS_TO_RPM


@njit(cache=True)
def engine_brake_torque_nm(t_s, wot_nm, tau_idle_nm, delay_s, blend_tau_s, full_from_start):
    """Engine output during tip-in: idle torque, then a first-order blend to WOT (eq. 7-14).

    tau = tau_idle + (tau_WOT - tau_idle) (1 - f), f(t) = exp(-(t - t_delay) / tau_blend)
    for t >= t_delay; tau_idle before. A stall start is already at WOT (no blend).
    """
    if full_from_start > 0.5:
        return wot_nm
    if t_s < delay_s:
        return tau_idle_nm
    if blend_tau_s <= 0.0:
        return wot_nm
    f = math.exp(-(t_s - delay_s) / blend_tau_s)
    return tau_idle_nm + (wot_nm - tau_idle_nm) * (1.0 - f)


@njit(cache=True)
def converter_torques_nm(engine_rpm, turbine_rpm, sr_grid, inv_k_star, torque_ratio):
    """Impeller and turbine torque of the open converter (eqs. 7-7, 7-8, 2-23).

    tau_e = (N_t^2 + N_e^2) * invK*(SR), invK* = 1 / K(SR)^2 / (1 + SR^2), N in rpm,
    K in rpm/sqrt(N m); tau_t = TR(SR) tau_e. Overrun (SR > 1) gives negative torques.
    """
    if engine_rpm <= 1e-6:
        return 0.0, 0.0, 0.0
    sr = turbine_rpm / engine_rpm
    ik = interp_uniform(sr, sr_grid, inv_k_star)
    tau_e = (turbine_rpm * turbine_rpm + engine_rpm * engine_rpm) * ik
    if sr > 1.0:
        tau_e = -tau_e
    return tau_e, interp_uniform(sr, sr_grid, torque_ratio) * tau_e, sr


@njit(cache=True)
def _engine_residual_nm(w, w_e0, n_t, net_other_nm, engine_inertia, dt_s, sr_grid, inv_k_star, torque_ratio):
    ti, _, _ = converter_torques_nm(w * RADPS_TO_RPM, n_t, sr_grid, inv_k_star, torque_ratio)
    return engine_inertia * (w - w_e0) / dt_s - net_other_nm + ti


@njit(cache=True)
def engine_speed_implicit_radps(w_e0, w_t, net_other_nm, engine_inertia, dt_s, sr_grid, inv_k_star, torque_ratio):
    """Engine speed after a step with the converter load taken implicitly (eqs. 7-8 to 7-11).

    Solves I_e (w_e1 - w_e0) / dt = tau_other - tau_e(w_e1, w_t) by safeguarded Newton
    iteration: tau_other is WOT torque less accessories (and clutch), tau_e the impeller
    torque of eq. 7-8. The impeller torque rises steeply with engine speed near the
    coupling point, where an explicit step would oscillate. Returns (w_e1, impeller
    torque, turbine torque, SR).
    """
    n_t = w_t * RADPS_TO_RPM
    lo = 0.0
    hi = max(w_e0, w_t) * 1.5 + dt_s * abs(net_other_nm) / engine_inertia + 10.0
    for _ in range(8):                      # make sure the bracket holds the root
        if _engine_residual_nm(hi, w_e0, n_t, net_other_nm, engine_inertia, dt_s, sr_grid, inv_k_star,
                               torque_ratio) > 0.0:
            break
        hi *= 2.0
    w = min(max(w_e0, lo), hi)
    h = 1e-4
    f_prev = np.inf
    for _ in range(80):
        f = _engine_residual_nm(w, w_e0, n_t, net_other_nm, engine_inertia, dt_s, sr_grid, inv_k_star, torque_ratio)
        if f > 0.0:
            hi = w
        else:
            lo = w
        if abs(f) < 1e-10 or hi - lo < 1e-10:
            break
        df = (_engine_residual_nm(w + h, w_e0, n_t, net_other_nm, engine_inertia, dt_s, sr_grid, inv_k_star,
                                  torque_ratio) - f) / h
        w_new = w - f / df if df > 0.0 else 0.5 * (lo + hi)
        if not (lo < w_new < hi) or abs(f) > 0.5 * abs(f_prev):   # not converging fast: bisect
            w_new = 0.5 * (lo + hi)
        f_prev = f
        w = w_new
    ti, tt, sr = converter_torques_nm(w * RADPS_TO_RPM, n_t, sr_grid, inv_k_star, torque_ratio)
    # the speed follows from the torque actually applied, so the engine's energy books close
    return w_e0 + dt_s * (net_other_nm - ti) / engine_inertia, ti, tt, sr


@njit(cache=True)
def interp_uniform(x, grid, values):
    """Linear interpolation on a uniform grid, clamped at the ends (O(1) version of np.interp)."""
    x0 = grid[0]
    dx = grid[1] - grid[0]
    u = (x - x0) / dx
    n = grid.size
    if u <= 0.0:
        return values[0]
    if u >= n - 1:
        return values[n - 1]
    i = int(u)
    f = u - i
    return values[i] + f * (values[i + 1] - values[i])


@njit(cache=True)
def clutch_torque_nm(available_nm, engine_radps, target_radps, engine_inertia, slip_time_s, capacity_nm):
    """Torque of a slipping friction clutch whose controller steers the engine to a target speed.

    The clutch takes what the engine offers less what would accelerate the engine towards
    the target in ``slip_time_s``: I_e dw_e/dt = tau_avail - tau_c = I_e (w_tgt - w_e) / T,
    limited to [0, capacity].
    """
    tau = available_nm - engine_inertia * (target_radps - engine_radps) / slip_time_s
    return min(max(tau, 0.0), capacity_nm)


@njit(cache=True)
def shift_profile(t_in_shift_s, shift_time_s, release_s, reduction):
    """Ratio-blend weight and torque-reduction factor during a shift (section 7.3.3.2, Fig. 7-8).

    Returns (w, f): ratio = r_old + w (r_new - r_old) with w rising linearly 0 -> 1 over the
    shift time; f falls linearly from 1 to 1 - reduction over the release time and recovers
    to 1 over the (longer) engagement time.
    """
    if shift_time_s <= 0.0:
        return 1.0, 1.0
    w = min(max(t_in_shift_s / shift_time_s, 0.0), 1.0)
    if t_in_shift_s < release_s:
        f = 1.0 - reduction * t_in_shift_s / release_s
    else:
        engage = shift_time_s - release_s
        x = (t_in_shift_s - release_s) / engage if engage > 0.0 else 1.0
        f = 1.0 - reduction * max(1.0 - x, 0.0)
    return w, f


@njit(cache=True)
def road_load_n(speed_mps, a_n, b_n_per_mps, c_n_per_mps2):
    """Road load A + B v + C v^2 (eqs. 2-25, 7-5), zero at standstill."""
    if speed_mps <= 0.0:
        return 0.0
    return a_n + b_n_per_mps * speed_mps + c_n_per_mps2 * speed_mps * speed_mps


@njit(cache=True)
def stage_efficiency(eta, forward, shift_factor):
    """Torque multiplier of a lossy stage: eta (x shift factor) driving, 1/eta back-driven."""
    return eta * shift_factor if forward else 1.0 / eta


@njit(cache=True)
def driveline_acceleration(tau_in_nm, spin_nm, inertia_in, r0, r1, eta_g, f_shift, speed_mps, dt_s,
                           i_tc, eta_tc, inertia_tc, i_fd, eta_fd, inertia_pinion, inertia_wheel,
                           radius_m, drag_wheel_nm, external_force_n, road_n, mass_kg):
    """Vehicle acceleration from the gearbox input torque through every stage (eqs. 7-4, 7-5, 7-12, 7-13).

    Speeds are tied to the vehicle speed v: wheel w_w = v/R, pinion i_fd w_w, gearbox output
    i_tc i_fd w_w, gearbox input r w_o. Each stage passes torque ratio x efficiency and loses
    the inertia torque I alpha of its parts (eq. 7-12); the ratio may change over the step
    (shift blend r0 -> r1), which adds I_in w_o dr/dt. Every torque is affine in the
    acceleration a, so m a = tau_wheel(a) / R - F_RL is solved exactly; efficiencies flip to
    1/eta where a stage is back-driven.

    Returns (a, gearbox input torque, gearbox output torque, transfer-case input torque,
    pinion torque, wheel torque, flags forward gear/tc/fd).
    """
    c_o = i_tc * i_fd / radius_m
    g0 = tau_in_nm - spin_nm - inertia_in * (r1 - r0) * c_o * speed_mps / dt_s
    g1 = -inertia_in * r1 * c_o
    r_mid = 0.5 * (r0 + r1)
    fg = True
    ft = True
    ff = True
    a = 0.0
    for it in range(4):
        eg = stage_efficiency(eta_g, fg, f_shift)
        et = stage_efficiency(eta_tc, ft, 1.0)
        ef = stage_efficiency(eta_fd, ff, 1.0)
        ti0 = r_mid * eg * g0                              # transfer-case input = gearbox output
        ti1 = r_mid * eg * g1 - inertia_tc * c_o
        p0 = i_tc * et * ti0                               # pinion (driveshaft + final drive)
        p1 = i_tc * et * ti1 - inertia_pinion * i_fd / radius_m
        w0 = i_fd * ef * p0 + external_force_n * radius_m - drag_wheel_nm
        w1 = i_fd * ef * p1 - inertia_wheel / radius_m
        a = (w0 / radius_m - road_n) / (mass_kg - w1 / radius_m)
        ng = (g0 + g1 * a) >= 0.0
        nt = (ti0 + ti1 * a) >= 0.0
        nf = (p0 + p1 * a) >= 0.0
        if (ng == fg and nt == ft and nf == ff) or it == 3:
            break
        fg, ft, ff = ng, nt, nf
    return a, fg, ft, ff, g0, g1, r_mid, ti0, ti1, p0, p1, w0, w1


@njit(cache=True)
def accel_torques(a, g0, g1, r_mid, eg, ti0, ti1, p0, p1, w0, w1):
    """Stage torques at a given acceleration (affine chain of :func:`driveline_acceleration`)."""
    return g0 + g1 * a, r_mid * eg * (g0 + g1 * a), ti0 + ti1 * a, p0 + p1 * a, w0 + w1 * a


@njit(cache=True)
def stage_loss_w(p_in_w, eta, forward):
    """Power lost in a stage with input power p_in: (1 - eta) p_in driving, (1/eta - 1)|p_in| back-driven."""
    return (1.0 - eta) * p_in_w if forward else (1.0 / eta - 1.0) * (-p_in_w)

