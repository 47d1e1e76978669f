"""The reverse model as one compiled pass over (time, state) (dissertation section 4.2.2).

:func:`demand_fused` gives the same :class:`StateTable` as the vectorised model in
:mod:`.demand` (kept there as the readable reference and the test oracle), but computes
gearbox -> converter -> engine -> fuel for every state in one numba kernel that writes
straight into the table's own arrays: no full-size temporaries (the gearbox's values of a
block of 64 steps, a few scalars of state per (gear, converter mode) carried from one step to
the next). A call runs the kernel over the two halves of the cycle on two threads
(:func:`_run_kernel`; :func:`threads`, ``TRACTIVE_THREADS``).

The vehicle-level terms that do not depend on the state (road load, wheel, axle, final
drive, driveshaft, transfer case) are (T,) vectors computed by the same vectorised
functions the reference uses. Inside the loop every physical relation is a small
``@njit`` helper named after the reference function it mirrors, so a change of
convention in the reference has one obvious place to follow here:

* ``_step_rate``: the time derivative of a speed over a step (the inertia terms),
* ``_open_converter`` / ``_converter_at_engine_speed``: the converter (eqs. 2-23, 4-15), with
  ``_closed_throttle_step`` / ``_closed_throttle_root`` for its closed-throttle fixed point,
* ``_accessory_torque``: the accessory load (eq. 2-21),
* ``_engine_side``: engine limits, fuel and feasibility (eqs. 4-18, 4-19).

Component curves reach the kernel as the uniform tables (x0, dx, values) and the regular
(speed, torque) fuel grid the components already hold, evaluated by the same clamped
linear formulas as :mod:`tractive.vehicle.interp`.
"""

from __future__ import annotations

import os
import threading
from collections import namedtuple

import numpy as np
from ..jit import Kernel, njit

from ..units import RADPS_TO_RPM, RPM_TO_RADPS
from .table import ABOVE_FULL_LOAD, ABOVE_MAX_SPEED, BELOW_IDLE, OK, StateTable, hardware_fields

_MODE_CODE = {"open": 0, "slip": 1, "locked": 2}


def _keep_freed_memory() -> None:
    """Let glibc keep freed heap memory for reuse instead of returning it to the system at once.

    Every reverse-model call allocates its table (a few MB) and frees the previous one; with
    glibc's defaults the freed top of the heap is trimmed and the next table pays a page fault
    per 4 KiB page on first write, which on this kind of machine cost more than the kernel.
    Arrays up to 32 MB come from the heap and up to 64 MB of freed heap is kept. No effect
    where glibc is not the allocator.
    """
    try:
        import ctypes
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):       # not glibc
        return
    m_trim_threshold, m_mmap_threshold = -1, -3
    mallopt(m_mmap_threshold, 32 * 1024 * 1024)
    mallopt(m_trim_threshold, 64 * 1024 * 1024)


_keep_freed_memory()


# ------------------------------------------------------------------ table lookups
@njit(cache=True, error_model="numpy", inline="always")
def _uniform_row(x, x0, inv_dx, v, c):
    """UniformTable1D on row ``c`` of a stack of equal-length tables: clamped linear lookup
    (``inv_dx`` = 1 / spacing; indexing the stack makes no array view per lookup)."""
    n = v.shape[1]
    f = (x - x0) * inv_dx
    f = min(max(f, 0.0), n - 1.0)
    i = min(int(f), n - 2)
    t = f - i
    return v[c, i] + (v[c, i + 1] - v[c, i]) * t


@njit(cache=True, error_model="numpy", inline="always")
def _grid_layer(x, y, x0, inv_dx, y0, inv_dy, v, c):
    """RegularGrid2D on layer ``c`` of a stack of grids: clamped bilinear lookup."""
    nx, ny = v.shape[1], v.shape[2]
    fx = (x - x0) * inv_dx
    fy = (y - y0) * inv_dy
    fx = min(max(fx, 0.0), nx - 1.0)
    fy = min(max(fy, 0.0), ny - 1.0)
    i = min(int(fx), nx - 2)
    j = min(int(fy), ny - 2)
    tx = fx - i
    ty = fy - j
    a = v[c, i, j] + (v[c, i + 1, j] - v[c, i, j]) * tx
    b = v[c, i, j + 1] + (v[c, i + 1, j + 1] - v[c, i, j + 1]) * tx
    return a + (b - a) * ty


@njit(cache=True, error_model="numpy", inline="always")
def _interp(x, xp, fp):
    """np.interp for one value (clamped piecewise-linear)."""
    n = xp.size
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    j = np.searchsorted(xp, x, side="right") - 1
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j]


# ------------------------------------------------------------------ physics helpers
@njit(cache=True, error_model="numpy", inline="always")
def _step_rate(x_now, x_prev, inv_dt, k):
    """Time derivative of x over step k, (x_k - x_{k-1}) / dt_k, zero at k = 0 (transmit.rate_of_change)."""
    if k == 0:
        return 0.0
    return (x_now - x_prev) * inv_dt


@njit(cache=True, error_model="numpy", inline="always")
def _ratio_stage_input(tau_out, ratio, eff):
    """transmit.input_torque_nm: forward power flow divides by eta, back-driven multiplies."""
    if tau_out >= 0.0:
        return tau_out / (ratio * eff)
    return tau_out * eff / ratio


@njit(cache=True, error_model="numpy", inline="always")
def _accessory_torque(n, acc):
    """Accessories.torque_nm at engine speed n (rpm): alternator power / crank speed plus the
    speed-polynomial drags. ``acc``: alternator electrical power / efficiency (W), then the
    constant, per-krpm and per-krpm^2 drag torques summed over the accessories that are on."""
    if n <= 0:
        return 0.0
    w = max(n * RPM_TO_RADPS, 1.0)
    krpm = n * 0.001
    return acc[0] / w + (acc[1] + (acc[2] + acc[3] * krpm) * krpm)


@njit(cache=True, error_model="numpy", inline="always")
def _speed_ratio_open(n_t, t_t, cv, cvt):
    """Speed ratio of the open converter at (turbine speed, torque): from K_T = N_t / sqrt|T_t|,
    the drive or (in overrun, when the converter has one) the overrun branch."""
    kt = n_t / np.sqrt(abs(t_t))
    if not np.isfinite(kt):
        kt = 1e12
    r = _OVER if (cv.has_over and t_t < 0) else _DRIVE
    sr = _uniform_row(kt, cv.x0[r], cv.idx[r], cvt, r)
    if n_t <= 0:
        sr = cv.sr_min
    return sr


@njit(cache=True, error_model="numpy", inline="always")
def _invert_open(n_t, t_t, cv, cvt):
    """TorqueConverter.invert_open for one (turbine speed, torque): (engine speed, impeller torque)."""
    sr = _speed_ratio_open(n_t, t_t, cv, cvt)
    if sr > 0:
        n_e = n_t / sr
    else:
        n_e = 0.0
    t_e = t_t / _uniform_row(sr, cv.x0[_TR], cv.idx[_TR], cvt, _TR)
    if sr <= 0:
        n_e = cv.k_stall * np.sqrt(abs(t_e))
    return n_e, t_e


@njit(cache=True, error_model="numpy", inline="always")
def _invert_open_speed(n_t, t_t, cv, cvt):
    """The engine speed of :func:`_invert_open` alone (no impeller torque unless at stall)."""
    sr = _speed_ratio_open(n_t, t_t, cv, cvt)
    if sr > 0:
        return n_t / sr
    return cv.k_stall * np.sqrt(abs(t_t / _uniform_row(sr, cv.x0[_TR], cv.idx[_TR], cvt, _TR)))


@njit(cache=True, error_model="numpy", inline="always")
def _converter_at_engine_speed(n_t, t_t_required, n_e, cv, cvt):
    """demand._converter_at_engine_speed: impeller torque at a fixed engine speed and brake power."""
    sr = n_t / max(n_e, 1.0)
    sr = min(max(sr, 0.0), cv.sr_max)
    sign = -1.0 if sr > 1.0 else 1.0
    t_imp = sign * (n_e / _uniform_row(sr, cv.x0[_K], cv.idx[_K], cvt, _K)) ** 2
    t_t_delivered = _uniform_row(sr, cv.x0[_TR], cv.idx[_TR], cvt, _TR) * t_imp
    brake = max(t_t_delivered - t_t_required, 0.0) * n_t * RPM_TO_RADPS
    return t_imp, brake


@njit(cache=True, error_model="numpy", inline="always")
def _engine_side(n_e, tau_req, brake, is_open, ep, ct_v, fl_v, fu_v, c, dfco, dfco_min_rpm, idle, feedback):
    """demand._engine_side for one moving state: limits, fuel, feasibility (eqs. 4-18, 4-19).
    ``ep[c]``: engine configuration c's table origins and inverse spacings (``_ENGINE_PARAMS``)."""
    tau_ct = _uniform_row(n_e, ep[c, _CT_X0], ep[c, _CT_IDX], ct_v, c)
    closed = tau_req < tau_ct
    if closed and feedback:          # without engine-braking feedback the brakes take no surplus
        brake = brake + (tau_ct - tau_req) * n_e * RPM_TO_RADPS
    tau_eng = max(tau_req, tau_ct)
    tau_max = _uniform_row(n_e, ep[c, _FL_X0], ep[c, _FL_IDX], fl_v, c)
    reason = OK
    if tau_req > tau_max:
        reason = ABOVE_FULL_LOAD
    if n_e > ep[c, _MAX_RPM]:
        reason = ABOVE_MAX_SPEED
    if (not is_open) and n_e < idle - 1e-9:
        reason = BELOW_IDLE
    fuel = _grid_layer(n_e, tau_eng, ep[c, _FU_X0], ep[c, _FU_IDX], ep[c, _FU_Y0], ep[c, _FU_IDY], fu_v, c)
    if dfco and closed and n_e >= dfco_min_rpm:
        fuel = 0.0
    frac = (tau_req - tau_ct) / (tau_max - tau_ct)
    return fuel, tau_eng, brake, reason, frac, tau_max


@njit(cache=True, error_model="numpy", inline="always")
def _closed_throttle_step(n_o, n_t, tau_t, alpha, idle, i_eng, acc, cv, cvt):
    """One pass of the closed-throttle fixed point (demand._closed_throttle_step): the engine
    speed at which the open converter passes what the engine at closed throttle absorbs at
    ``n_o`` (or the trace's own turbine torque, when that is less negative)."""
    t_avail = (_uniform_row(n_o, cv.x0[_CT], cv.idx[_CT], cvt, _CT) - _accessory_torque(n_o, acc)
               - i_eng * alpha)
    sr_guess = n_t / max(n_o, 1.0)
    t_t_eff = max(tau_t, _uniform_row(sr_guess, cv.x0[_TR], cv.idx[_TR], cvt, _TR) * t_avail)
    return max(_invert_open_speed(n_t, t_t_eff, cv, cvt), idle)


@njit(cache=True, error_model="numpy")
def _closed_throttle_root(a, h_a, b, h_b, n_t, tau_t, alpha, idle, i_eng, acc, cv, cvt):
    """demand._closed_throttle_root for one state: h(n) = g(n) - n changes sign between the
    passes ``a`` and ``b`` (``h_a``, ``h_b``): the speed where it does, a root or g's jump, by
    the Illinois method."""
    x = b
    side = 0
    for _ in range(_ROOT_ITERATIONS):
        x = (a * h_b - b * h_a) / (h_b - h_a)
        h_x = _closed_throttle_step(x, n_t, tau_t, alpha, idle, i_eng, acc, cv, cvt) - x
        if abs(h_x) <= _ROOT_TOL * x:
            break
        if h_x * h_b > 0.0:
            b, h_b = x, h_x
            if side == -1:
                h_a *= 0.5
            side = -1
        else:
            a, h_a = x, h_x
            if side == 1:
                h_b *= 0.5
            side = 1
    return x


#: the closed-throttle fixed point's root search (a 2-cycle of the plain passes): at most this
#: many Illinois steps, to a residual of this share of the engine speed
_ROOT_ITERATIONS = 60
_ROOT_TOL = 1e-12


@njit(cache=True, error_model="numpy", inline="always")
def _open_converter(n_t, tau_t, alpha, use_own_alpha, n_pre_prev, rdt, k, idle, i_eng, acc, cv, cvt, feedback):
    """demand._open_converter for one (turbine speed, torque): returns (engine speed, impeller
    torque, brake power, engine speed before the closed-throttle fix).

    Below idle the idle governor holds idle and the converter creeps; when the engine would
    have to brake harder than its closed-throttle torque it sits at closed throttle and the
    converter moves toward coupling (fixed point, section 4.3.1.3). ``alpha`` is the engine's
    acceleration over the step; with ``use_own_alpha`` it is taken instead from this call's
    engine speed before the fix and ``n_pre_prev`` (how the end-of-step speed is found).
    """
    brake = 0.0
    n_e, t_imp = _invert_open(n_t, tau_t, cv, cvt)
    creep = n_e < idle
    if creep:
        n_e = idle
        t_imp, brake = _converter_at_engine_speed(n_t, tau_t, idle, cv, cvt)
    n_pre = n_e
    if use_own_alpha:
        alpha = _step_rate(n_e, n_pre_prev, rdt, k) * RPM_TO_RADPS
    if feedback and not creep:
        tau_ct = _uniform_row(n_e, cv.x0[_CT], cv.idx[_CT], cvt, _CT)   # engine configuration 0's
        if t_imp + i_eng * alpha + _accessory_torque(n_e, acc) < tau_ct:
            n_o = n_e
            n_last = n_e
            d_last = 0.0
            d_prev = 0.0
            done = False
            for _ in range(8):
                n_new = _closed_throttle_step(n_o, n_t, tau_t, alpha, idle, i_eng, acc, cv, cvt)
                done = abs(n_new - n_o) <= 1e-13 * n_o      # converged: further passes change nothing
                d_prev = d_last
                d_last = n_new - n_o
                n_last = n_o
                n_o = n_new
                if done:
                    break
            if not done and d_prev * d_last < 0.0:          # the last passes alternate: h changes sign
                n_o = _closed_throttle_root(n_last - d_prev, d_prev, n_last, d_last, n_t, tau_t, alpha, idle,
                                            i_eng, acc, cv, cvt)
            # the converter relation is the final word: impeller torque from (N_e / K(SR))^2
            n_e = n_o
            t_imp, brake = _converter_at_engine_speed(n_t, tau_t, n_o, cv, cvt)
    # a use of the table stack on every path to the end: numba then holds one reference to it for
    # the whole kernel instead of counting references on each branch (atomic operations, ~7 %)
    n_pre += 0.0 * cvt.shape[0]
    return n_e, t_imp, brake, n_pre


@njit(cache=True, error_model="numpy", inline="always")
def _slip_rpm(n_t, slip_const, slip_x, slip_y):
    """TorqueConverter.slip_speed_rpm: the controlled slip, constant or a table over turbine speed."""
    if slip_x.size == 0:
        return slip_const
    return _interp(n_t, slip_x, slip_y)


@njit(cache=True, error_model="numpy", inline="always")
def _coupled_engine_speed(mode, has_conv, n_t, tau_t, g, idle, slip):
    """demand._coupled_engine_speed_rpm (moving): locked, converter slip (``slip`` rpm), DCT launch clutch."""
    if mode == 1:
        return max(n_t + slip, 0.0) if tau_t >= 0 else max(n_t - slip, 0.0)
    if not has_conv and n_t < idle and g < 2:
        return idle          # no converter: the launch clutch holds idle below it in gears 1-2
    return n_t


# ------------------------------------------------------------------ the kernel
#: time steps per block: the kernel runs gear by gear and mode by mode over a block of steps, so
#: that each mode's loop is small enough to compile tight (the open converter's code is not in
#: the coupled modes' loop), while a block's rows of the table stay in cache between the passes
_BLOCK = 64


@njit(cache=True, error_model="numpy", nogil=True)
def _kernel(tau_o, w_o, a_o, half_dt, inv_dt, moving_t, moving_end_t, ratios, gb_eff, gb_inertia, gb_spin_c,
            gb_spin_k, gb_static, modes, cv, cvt, has_conv, slip_const, slip_x, slip_y, i_eng, idle, acc, ep, ct_v, fl_v,
            fu_v, n_cyl, dfco, dfco_min_rpm, feedback, st_fuel, st_tau, st_tmax, st_frac,
            fuel, n_e_out, n_end_out, tau_eng_out, tau_req_out, n_t_out, tau_t_out, frac_out, brake_out,
            reason_out, tmax_out, k_base, end_prev, end_pre_prev):
    """Fill the StateTable arrays (T, S); state s = cylinder * (G M) + mode * G + gear.

    Time steps as in :mod:`tractive.timestep`: every shaft at its step-mean speed with the
    step's acceleration; each state's engine speed is its coupling at the step-mean turbine
    speed (operating point) and at the step's end (for the engine-inertia term, whose
    acceleration is the backward difference of the end speeds of the same state).

    Steps go in blocks of ``_BLOCK``: per block, first the gearbox of every gear (kept in
    small (block, G) arrays), then each converter mode over the block. A column's state
    carried from step to step (its previous end speed) is the same whatever the order, so
    the result does not depend on the blocking.

    The arrays may be a run of rows ``k_base ...`` of the cycle's (row ``k`` here is row
    ``k_base + k`` of the cycle; the first row of the cycle has no acceleration). What one
    step hands the next, per (mode, gear) column, is in ``end_prev`` (the engine speed at the
    step's end) and ``end_pre_prev`` (the open converter's end speed before the closed-throttle
    fix), read at the start and left as the last row's: zeros for the first row of a cycle.

    Component tables come as plain arrays and tuples of scalars (``cv``, ``acc``; ``ep`` a
    2-D array), never as tuples holding arrays: numba reference-counts every array it takes
    out of a tuple inside the loop, which cost more than the physics.
    """
    n_steps = tau_o.size
    n_g = ratios.size
    n_m = modes.size
    half = n_g * n_m
    fixed_gb = gb_static.shape[0] > 0
    nt_b = np.empty((_BLOCK, n_g))    # step-mean turbine speed, rpm
    nte_b = np.empty((_BLOCK, n_g))   # turbine speed at the step's end, rpm
    tt_b = np.empty((_BLOCK, n_g))    # turbine torque, N m
    sm_b = np.empty((_BLOCK, n_g))    # converter clutch slip at the step's mean and end (slip mode)
    se_b = np.empty((_BLOCK, n_g))
    for k0 in range(0, n_steps, _BLOCK):
        k1 = min(k0 + _BLOCK, n_steps)
        for k in range(k0, k1):
            b = k - k0
            for g in range(n_g):
                # gearbox (eqs. 4-13, 4-14): step-mean input speed, acceleration and torque of gear g
                r = ratios[g]
                w_in = w_o[k] * r
                a_in = a_o[k] * r
                n_t = w_in * RADPS_TO_RPM
                n_t_end = (w_in + a_in * half_dt[k]) * RADPS_TO_RPM
                tau_in = gb_static[k, g] if fixed_gb else _ratio_stage_input(tau_o[k], r, gb_eff[g])
                spin = gb_spin_c + gb_spin_k * n_t * 0.001 if n_t > 0 else 0.0
                tau_t = tau_in + gb_inertia[g] * a_in + spin
                if has_conv:
                    tau_t += cv.turbine_inertia * a_in
                nt_b[b, g] = n_t
                nte_b[b, g] = n_t_end
                tt_b[b, g] = tau_t
                for m in range(n_m):
                    j = m * n_g + g
                    for c in range(n_cyl):
                        n_t_out[k, c * half + j] = n_t
                        tau_t_out[k, c * half + j] = tau_t
                    if not moving_t[k]:
                        # at rest through the step: the engine idles in every state (section 4.4)
                        for c in range(n_cyl):
                            s = c * half + j
                            n_e_out[k, s] = idle
                            n_end_out[k, s] = idle
                            fuel[k, s] = st_fuel[c]
                            tau_eng_out[k, s] = st_tau[c]
                            tau_req_out[k, s] = st_tau[c]
                            brake_out[k, s] = 0.0
                            reason_out[k, s] = OK
                            frac_out[k, s] = st_frac[c]
                            tmax_out[k, s] = st_tmax[c]
        # The open converter and the coupled modes have a loop each, and each writes its states'
        # columns itself: the same dozen store lines twice. With a shared inline helper taking the
        # output arrays, numba put runs of 13 NRT_incref / NRT_decref calls in the compiled loop
        # and the kernel took twice as long (3.18 against 1.59 ms, pickup on UDDS).
        for m in range(n_m):
            mode = modes[m]
            if mode == 1:
                # the converter clutch's slip at the step's mean and end turbine speeds
                for k in range(k0, k1):
                    b = k - k0
                    for g in range(n_g):
                        sm_b[b, g] = _slip_rpm(nt_b[b, g], slip_const, slip_x, slip_y)
                        se_b[b, g] = _slip_rpm(nte_b[b, g], slip_const, slip_x, slip_y)
            if mode == 0:
                for k in range(k0, k1):
                    b = k - k0
                    rdt = inv_dt[k]
                    moving_end = moving_end_t[k]
                    if not moving_t[k]:          # (the row was filled in the gearbox pass)
                        for g in range(n_g):
                            end_prev[m * n_g + g] = idle
                            end_pre_prev[m * n_g + g] = idle
                        continue
                    for g in range(n_g):
                        j = m * n_g + g
                        tau_t = tt_b[b, g]
                        # the coupling at the step's end (idle if the vehicle is at rest there) ...
                        if not moving_end:
                            n_end = idle
                            end_pre_prev[j] = idle
                        else:
                            n_end, _t, _b, n_pre = _open_converter(nte_b[b, g], tau_t, 0.0, True, end_pre_prev[j],
                                                                   rdt, k_base + k, idle, i_eng, acc, cv, cvt, feedback)
                            end_pre_prev[j] = n_pre
                        # ... gives the engine's acceleration over the step (eq. 2-21, inertia term)
                        alpha = _step_rate(n_end, end_prev[j], rdt, k_base + k) * RPM_TO_RADPS
                        end_prev[j] = n_end
                        # and at the step-mean turbine speed the operating point
                        n_e, t_imp, brake, _p = _open_converter(nt_b[b, g], tau_t, alpha, False, 0.0, rdt, k_base + k, idle,
                                                                i_eng, acc, cv, cvt, feedback)
                        tau_r = t_imp + i_eng * alpha + _accessory_torque(n_e, acc)      # eq. 2-21 (inverted)
                        for c in range(n_cyl):
                            s = c * half + j
                            f, te, bk, rs, fr, tm = _engine_side(n_e, tau_r, brake, True, ep, ct_v, fl_v, fu_v,
                                                                 c, dfco, dfco_min_rpm, idle, feedback)
                            n_e_out[k, s] = n_e
                            n_end_out[k, s] = n_end
                            fuel[k, s] = f
                            tau_eng_out[k, s] = te
                            tau_req_out[k, s] = tau_r
                            brake_out[k, s] = bk
                            reason_out[k, s] = rs
                            frac_out[k, s] = fr
                            tmax_out[k, s] = tm
            else:
                for k in range(k0, k1):
                    b = k - k0
                    rdt = inv_dt[k]
                    moving_end = moving_end_t[k]
                    if not moving_t[k]:          # (the row was filled in the gearbox pass)
                        for g in range(n_g):
                            end_prev[m * n_g + g] = idle
                            end_pre_prev[m * n_g + g] = idle
                        continue
                    for g in range(n_g):
                        j = m * n_g + g
                        tau_t = tt_b[b, g]
                        if not moving_end:
                            n_end = idle
                            end_pre_prev[j] = idle
                        else:
                            n_end = _coupled_engine_speed(mode, has_conv, nte_b[b, g], tau_t, g, idle, se_b[b, g])
                        alpha = _step_rate(n_end, end_prev[j], rdt, k_base + k) * RPM_TO_RADPS
                        end_prev[j] = n_end
                        n_e = _coupled_engine_speed(mode, has_conv, nt_b[b, g], tau_t, g, idle, sm_b[b, g])
                        tau_r = tau_t + i_eng * alpha + _accessory_torque(n_e, acc)      # eq. 2-21 (inverted)
                        brake = 0.0
                        for c in range(n_cyl):
                            s = c * half + j
                            f, te, bk, rs, fr, tm = _engine_side(n_e, tau_r, brake, False, ep, ct_v, fl_v, fu_v,
                                                                 c, dfco, dfco_min_rpm, idle, feedback)
                            n_e_out[k, s] = n_e
                            n_end_out[k, s] = n_end
                            fuel[k, s] = f
                            tau_eng_out[k, s] = te
                            tau_req_out[k, s] = tau_r
                            brake_out[k, s] = bk
                            reason_out[k, s] = rs
                            frac_out[k, s] = fr
                            tmax_out[k, s] = tm


# ------------------------------------------------------------------ packing the components
#: rows of the open converter's table stack: K_T -> SR (drive, overrun), SR -> torque ratio,
#: SR -> K, and the closed-throttle torque of engine configuration 0 (for the fixed point)
_DRIVE, _OVER, _TR, _K, _CT = 0, 1, 2, 3, 4
#: the converter's scalars; ``x0`` and ``idx`` (1 / spacing) are per row of the table stack
ConverterTables = namedtuple("ConverterTables", ["x0", "idx", "has_over", "sr_min", "sr_max", "k_stall",
                                                 "turbine_inertia"])
#: columns of the engine parameter array ``ep`` (one row per engine configuration)
_CT_X0, _CT_IDX, _FL_X0, _FL_IDX, _FU_X0, _FU_IDX, _FU_Y0, _FU_IDY, _MAX_RPM = range(9)

_NO_TABLES = np.zeros((5, 2))


def _stack(tables) -> np.ndarray:
    """Uniform tables as the rows of one array; a shorter one is padded with its last value, which
    its clamped lookup returns beyond its end anyway."""
    n = max(t.values.size for t in tables)
    out = np.empty((len(tables), n))
    for r, t in enumerate(tables):
        out[r, :t.values.size] = t.values
        out[r, t.values.size:] = t.values[-1]
    return out


def _converter_tables(conv, closed_throttle) -> tuple[ConverterTables, np.ndarray]:
    """The open converter's scalars and its (5, N) stack of uniform tables (rows ``_DRIVE`` ...
    ``_CT``; ``closed_throttle`` is engine configuration 0's closed-throttle curve)."""
    if conv is None:
        return ConverterTables((0.0,) * 5, (1.0,) * 5, False, 0.0, 1.0, 0.0, 0.0), _NO_TABLES
    inv = conv._inv
    if "fused" not in inv:
        drive, k, tr = inv["drive_fn"], inv["k"], inv["tr"]
        ov = inv["over_fn"] if inv["over"] is not None else drive
        inv["fused"] = ((drive, ov, tr, k), (float(inv["drive"][1][0]), float(conv.speed_ratio[-1]),
                                             float(conv.k_factor(0.0)), float(conv.turbine_inertia_kg_m2)))
    tables, (sr_min, sr_max, k_stall, inertia) = inv["fused"]
    rows = (*tables, closed_throttle)
    return (ConverterTables(tuple(float(r.x0) for r in rows), tuple(1.0 / r.dx for r in rows),
                            inv["over"] is not None, sr_min, sr_max, k_stall, inertia), _stack(rows))


def _engine_tables(engines, min_map: float):
    """Per engine configuration: the parameter array ``ep`` (C, 9) and the closed-throttle,
    full-load and fuel tables stacked over configurations."""
    cts = [e._closed_curve(min_map) for e in engines]
    fls = [e._full_load for e in engines]
    fus = [e.fuel_grid for e in engines]
    if len({g.values.shape for g in fus}) > 1:
        raise ValueError("engine configurations with fuel grids of different sizes")   # pragma: no cover
    ep = np.array([[c.x0, 1.0 / c.dx, f.x0, 1.0 / f.dx, g.x0, 1.0 / g.dx, g.y0, 1.0 / g.dy, e.max_rpm]
                   for c, f, g, e in zip(cts, fls, fus, engines)], dtype=np.float64)
    return ep, _stack(cts), _stack(fls), np.stack([g.values for g in fus])


def _accessory_params(acc) -> tuple[float, float, float, float]:
    """Accessories.torque_nm's parameters for the kernel: alternator W, drag c + c1 krpm + c2 krpm^2."""
    c0 = acc.power_steering_nm + (acc.ac_nm if acc.ac_on else 0.0) + acc.fan_nm
    c1 = acc.power_steering_nm_per_krpm + (acc.ac_nm_per_krpm if acc.ac_on else 0.0)
    return (float(acc.alternator_current_a * acc.alternator_voltage_v / acc.alternator_efficiency),
            float(c0), float(c1), float(acc.fan_nm_per_krpm2))


def _standstill_values(vehicle, engines, min_map, opt):
    """Per engine configuration: fuel, torque, full-load torque and torque fraction at idle (section 4.4)."""
    eng, conv = vehicle.engine, vehicle.converter
    idle = eng.idle_rpm
    one = np.array([idle])
    out = np.empty((4, len(engines)))
    for c, e in enumerate(engines):
        acc_idle = float(vehicle.accessories.torque_nm(one)[0])
        if conv is not None and opt.idle_in_drive > 0:
            stall_drag = float((idle / conv.k_factor(np.array([0.0]))[0]) ** 2)
            acc_idle = min(acc_idle + opt.idle_in_drive * stall_drag, float(e.max_torque_nm(one)[0]))
        tmax = float(e.max_torque_nm(one)[0])
        ct_idle = float(e.closed_throttle_torque_nm(one, min_map)[0])
        out[:, c] = (float(e.fuel_g_per_s(one, np.array([acc_idle]))[0]), acc_idle, tmax,
                     (acc_idle - ct_idle) / (tmax - ct_idle))
    return out


def _gearbox_static_torque(gearbox, tau_o, w_o) -> np.ndarray:
    """Gearbox input torque before inertia and spin loss, (T, G), for gears with an efficiency map
    (solved by fixed-point iteration as in the reference); empty when every gear is constant."""
    if all(e.is_constant for e in gearbox.efficiencies):
        return np.empty((0, 0))
    from ..vehicle.transmit import input_torque_nm, solve_input_torque_nm
    out = np.empty((tau_o.size, gearbox.n_gears))
    for g, (r, e) in enumerate(zip(gearbox.ratios, gearbox.efficiencies)):
        if e.is_constant:
            out[:, g] = input_torque_nm(tau_o, r, e.constant)
        else:
            out[:, g], _ = solve_input_torque_nm(tau_o, r, w_o * r * RADPS_TO_RPM, e)
    return out


_WHEEL_MEMO: dict = {}          # (id(cycle), road load, wheel radius) -> (cycle, WheelDemand)
_WHEEL_MEMO_SIZE = 16


def _wheel_demand(vehicle, cycle):
    """:func:`.demand.wheel_demand`, memoised per (cycle, road load, wheel radius): a study runs
    the same cycles on many powertrains of one body. Only for a :class:`DriveCycle` (immutable,
    read-only arrays; the entry holds it, so its id stays its own); the arrays handed out are
    read-only, so no table can change another's."""
    from ..cycles.cycle import DriveCycle
    from .demand import wheel_demand
    key = None
    if isinstance(cycle, DriveCycle):
        try:
            key = (id(cycle), vehicle.roadload, float(vehicle.driveline.wheels.radius_m))
            hash(key)
        except TypeError:
            key = None
    if key is None:
        return wheel_demand(vehicle, cycle)
    hit = _WHEEL_MEMO.get(key)
    if hit is not None and hit[0] is cycle:
        return hit[1]
    wd = wheel_demand(vehicle, cycle)
    for a in wd:
        a.setflags(write=False)
    if len(_WHEEL_MEMO) >= _WHEEL_MEMO_SIZE:
        _WHEEL_MEMO.pop(next(iter(_WHEEL_MEMO)))
    _WHEEL_MEMO[key] = (cycle, wd)
    return wd


def _vehicle_arguments(vehicle, space, min_map: float, opt) -> tuple[tuple, tuple]:
    """The kernel's arguments that depend on the vehicle and the options alone, not on the
    cycle: (the gearbox's, before its cycle-dependent static torque; the converter's, the
    engines', the accessories' and the options'). Kept in ``vehicle.derived``, so a vehicle
    run over several cycles (a study's four, say) builds its tables once; the kernel only
    reads them."""
    key = ("fused-kernel", space, min_map, opt)
    hit = vehicle.derived.get(key)
    if hit is not None:
        return hit
    eng, conv, gb = vehicle.engine, vehicle.converter, vehicle.gearbox
    engines = [eng]
    if space.cylinder_modes[1:]:
        engines.append(vehicle.deactivated_engine or eng)
    gb_eff = np.array([e.constant for e in gb.efficiencies], dtype=np.float64)
    modes = np.array([_MODE_CODE[m] for m in space.converter_modes], dtype=np.int64)
    slip_x = slip_y = np.empty(0)
    slip_const = 0.0
    if conv is not None:
        slip_const = float(conv.slip_rpm)
        if conv.slip_table_rpm is not None:
            slip_x = np.asarray(conv.slip_table_turbine_rpm, dtype=np.float64)
            slip_y = np.asarray(conv.slip_table_rpm, dtype=np.float64)
    st = _standstill_values(vehicle, engines, min_map, opt)
    gearbox_args = (np.asarray(gb.ratios, dtype=np.float64), gb_eff, np.asarray(gb.inertia_kg_m2, dtype=np.float64),
                    float(gb.spin_loss_nm), float(gb.spin_loss_nm_per_krpm))
    component_args = (modes, *_converter_tables(conv, eng._closed_curve(min_map)), conv is not None, slip_const,
                      slip_x, slip_y, float(vehicle.engine_side_inertia_kg_m2), float(eng.idle_rpm),
                      _accessory_params(vehicle.accessories), *_engine_tables(engines, min_map), len(engines),
                      bool(opt.decel_fuel_cutoff), float(opt.dfco_min_rpm),
                      bool(getattr(opt, "engine_braking_feedback", True)), st[0], st[1], st[2], st[3])
    vehicle.derived[key] = gearbox_args, component_args
    return gearbox_args, component_args


_CYCLE_MEMO: dict = {}      # (id(vehicle), id(cycle)) -> (weakref to the vehicle, cycle, WheelDemand, inputs)
_CYCLE_MEMO_SIZE = 16
_CYCLE_MEMO_MAX_STEPS = 100_000   # longer cycles: the kernel dwarfs these, and they are not kept


def _cycle_arguments(vehicle, cycle, wd, dt) -> tuple:
    """The kernel's (T,) inputs of ``vehicle`` on ``cycle``: transmission output torque, speed and
    acceleration (the same vectorised functions as the reference), half and inverse step lengths,
    moving through the step / at its end, and the gearbox's static input torque. Memoised per
    (vehicle, :class:`DriveCycle`) - both immutable; the entry holds the cycle and a weak
    reference to the vehicle, so neither id is reused while it is there: a vehicle run again on
    the same cycle (a benchmark, a rule-set study, a sweep's cycle pair) skips them. Only the
    kernel reads them; nothing of them is handed out in the table."""
    import weakref
    from ..cycles.cycle import DriveCycle
    key = None
    if isinstance(cycle, DriveCycle) and dt.size <= _CYCLE_MEMO_MAX_STEPS:
        key = (id(vehicle), id(cycle))
        hit = _CYCLE_MEMO.get(key)
        if hit is not None and hit[0]() is vehicle and hit[1] is cycle and hit[2] is wd:
            return hit[3]
    tau_o, w_o, a_o = (np.ascontiguousarray(x, dtype=np.float64) for x in
                       vehicle.driveline.transmission_output(wd.torque_nm, wd.speed_radps, wd.accel_radps2))
    with np.errstate(divide="ignore"):
        inv_dt = np.where(np.isfinite(1.0 / dt), 1.0 / dt, 0.0)
    half_dt = np.where(np.isfinite(dt), 0.5 * dt, 0.0)
    moving, moving_end = ~wd.standstill, np.asarray(cycle.speed_mps) > 0.0
    out = (tau_o, w_o, a_o, half_dt, inv_dt, moving, moving_end, _gearbox_static_torque(vehicle.gearbox, tau_o, w_o))
    if key is not None:
        try:
            ref = weakref.ref(vehicle)
        except TypeError:
            return out
        if len(_CYCLE_MEMO) >= _CYCLE_MEMO_SIZE:
            _CYCLE_MEMO.pop(next(iter(_CYCLE_MEMO)))
        _CYCLE_MEMO[key] = (ref, cycle, wd, out)
    return out


# ------------------------------------------------------------------ two threads over time
#: cycles shorter than this run in one thread (the hand-over costs about 0.05 ms)
PARALLEL_MIN_STEPS = 400
_THREADS: int | None = None      # set_threads(); None: TRACTIVE_THREADS, else 2 on a multi-core machine
_HELPER = None                   # (pid, ThreadPoolExecutor) of the second thread
_HELPER_LOCK = threading.Lock()


def set_threads(n: int | None) -> None:
    """Threads one reverse-model call may use (1 or 2; None: the default). Worker processes
    of a pool (:mod:`tractive.workers`) set 1: the pool already has a process per core."""
    global _THREADS
    if n is not None and int(n) not in (1, 2):
        raise ValueError(f"threads must be 1 or 2, not {n!r}")
    _THREADS = None if n is None else int(n)


def threads() -> int:
    """Threads a reverse-model call uses: :func:`set_threads`, else ``TRACTIVE_THREADS`` (1 or
    2) from the environment, else 2 when this machine has more than one core."""
    if _THREADS is not None:
        return _THREADS
    env = os.environ.get("TRACTIVE_THREADS", "").strip()
    if env in ("1", "2"):
        return int(env)
    return _CORES_THREADS


_CORES_THREADS = 2 if (os.cpu_count() or 1) > 1 else 1


def _forget_helper_in_child() -> None:
    """A forked child has no second thread (fork copies only the calling thread), and the lock
    may have been held by a thread that is not there: both start afresh."""
    global _HELPER, _HELPER_LOCK
    _HELPER = None
    _HELPER_LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_helper_in_child)


def _helper():
    """The second thread, created on first use (and in a process of its own, see above)."""
    global _HELPER
    with _HELPER_LOCK:
        if _HELPER is None or _HELPER[0] != os.getpid():
            from concurrent.futures import ThreadPoolExecutor
            _HELPER = (os.getpid(), ThreadPoolExecutor(max_workers=1, thread_name_prefix="tractive-demand"))
        return _HELPER[1]


#: the second thread starts its rows about this many state-steps' time after the first
#: (hand-over, wake-up, its two rows of carry): measured best splits of the pickup (15 states)
#: on UDDS, HWFET, US06 and ten UDDS in a row lie 20-70 rows past the middle
HANDOVER_STATE_STEPS = 1000


def _split_row(n_steps: int, split_at: int | None, n_states: int = 1) -> int:
    """The first row of the second thread's run, 0 for one run. The kernel releases the GIL
    only as numba's dispatcher (an ahead-of-time build holds it), so only then is it split."""
    if split_at is not None:
        return split_at if 2 <= split_at < n_steps else 0
    if n_steps < PARALLEL_MIN_STEPS or threads() < 2 or isinstance(_kernel, Kernel):
        return 0
    return min(n_steps // 2 + HANDOVER_STATE_STEPS // max(n_states, 1), n_steps - 2)


def _run_kernel(cyc, gb_static, gearbox_args, component_args, outputs, half: int, split_at) -> None:
    """Fill ``outputs`` over the cycle, in one run or as two runs of rows on two threads.

    The second run starts at row h with the carry (the end speeds of row h - 1, see
    :func:`_kernel`), which depends only on rows h - 2 and h - 1: the open converter's end
    speed before the closed-throttle fix is a function of its own step, and the end speed of
    row h - 1 of it and of row h - 2's. So the second thread first runs rows h - 2 and h - 1
    into scratch rows from a zero carry, then its own; both runs are bit for bit the rows of
    one run (``tests/test_fused.py``)."""
    n_steps = cyc[0].size

    def run(lo, hi, outs, carry):
        gb = gb_static[lo:hi] if gb_static.shape[0] else gb_static
        _kernel(*(x[lo:hi] for x in cyc), *gearbox_args, gb, *component_args, *outs, lo, *carry)

    h = _split_row(n_steps, split_at, outputs[0].shape[1])
    if h == 0:
        run(0, n_steps, outputs, (np.zeros(half), np.zeros(half)))
        return

    def second():
        carry = (np.zeros(half), np.zeros(half))
        scratch = tuple(np.empty((2,) + o.shape[1:], dtype=o.dtype) for o in outputs)
        run(h - 2, h, scratch, carry)
        run(h, n_steps, tuple(o[h:] for o in outputs), carry)

    future = _helper().submit(second)
    run(0, h, tuple(o[:h] for o in outputs), (np.zeros(half), np.zeros(half)))
    future.result()


def demand_fused(vehicle, cycle, options=None, *, split_at: int | None = None) -> StateTable:
    """The :class:`StateTable` of ``vehicle`` over ``cycle``, computed by the fused kernel.

    ``split_at`` (tests): run the rows from there on in a second thread whatever the
    cycle's length or :func:`threads` (0: one run); None leaves it to :func:`_split_row`."""
    from .demand import DemandOptions, state_space_for

    opt = options or DemandOptions()
    eng = vehicle.engine
    space = state_space_for(vehicle, opt.cylinder_modes)
    dt = cycle.dt_s
    min_map = eng.default_min_map_kpa if opt.min_map_kpa is None else float(opt.min_map_kpa)

    wd = _wheel_demand(vehicle, cycle)
    standstill = wd.standstill
    dt = np.asarray(dt, dtype=np.float64)
    tau_o, w_o, a_o, half_dt, inv_dt, moving, moving_end, gb_static = _cycle_arguments(vehicle, cycle, wd, dt)

    gearbox_args, component_args = _vehicle_arguments(vehicle, space, min_map, opt)

    n_t, n_s = tau_o.size, space.n_states
    arrays = {name: np.empty((n_t, n_s)) for name in (
        "fuel_g_per_s", "engine_speed_rpm", "engine_speed_end_rpm", "engine_torque_nm", "required_torque_nm", "turbine_speed_rpm",
        "turbine_torque_nm", "torque_fraction", "brake_power_w", "full_load_torque_nm")}
    reason = np.empty((n_t, n_s), dtype=np.int8)
    a = arrays
    outputs = (a["fuel_g_per_s"], a["engine_speed_rpm"], a["engine_speed_end_rpm"], a["engine_torque_nm"],
               a["required_torque_nm"], a["turbine_speed_rpm"], a["turbine_torque_nm"], a["torque_fraction"],
               a["brake_power_w"], reason, a["full_load_torque_nm"])
    _run_kernel((tau_o, w_o, a_o, half_dt, inv_dt, moving, moving_end), gb_static, gearbox_args, component_args,
                outputs, space.n_gears * len(space.converter_modes), split_at)

    window_ok = np.ones((n_t, n_s), dtype=bool)        # set by coupling.deactivation_window
    table = StateTable(
        cycle_name=cycle.name, states=space, time_s=cycle.time_s, dt_s=dt, speed_mps=cycle.speed_mps,
        grade=cycle.grade, wheel_force_n=wd.force_n, wheel_power_w=wd.power_w, standstill=standstill,
        reason=reason, min_map_kpa=min_map, cylinder_window_ok=window_ok,
        mean_speed_mps=wd.mean_speed_mps, **hardware_fields(vehicle), **arrays)
    from .coupling import finish
    return finish(table, vehicle, opt)       # DCT clutch slip, deactivation slip and window, as the reference
