"""Unit conversion constants. SI inside; convert once, at load.

Multiply a value in the named unit by the constant to get SI.
"""

from __future__ import annotations

from functools import lru_cache

import math

from .constants import STANDARD_GRAVITY_MPS2

LB_TO_KG = 0.45359237
LBF_TO_N = 4.4482216152605
MPH_TO_MPS = 0.44704
MILE_TO_M = 1609.344
KMH_TO_MPS = 1.0 / 3.6
FTLB_TO_NM = 1.3558179483314
LBFT2_TO_KGM2 = 0.0421401100938  # lb*ft^2 to kg*m^2
INCH_TO_M = 0.0254
PSI_TO_KPA = 6.894757293168
HP_TO_KW = 0.745699872
GALLON_TO_L = 3.785411784
RPM_TO_RADPS = 2.0 * math.pi / 60.0
RADPS_TO_RPM = 60.0 / (2.0 * math.pi)
G_MPS2 = STANDARD_GRAVITY_MPS2          # the unit "g" (tractive.constants)
KG_PER_H_TO_G_PER_S = 1000.0 / 3600.0
# K-factor: rpm/sqrt(ft-lb) -> rpm/sqrt(N m)
KFACTOR_FTLB_TO_NM = 1.0 / math.sqrt(FTLB_TO_NM)

# Suffix conversions for input files: a key ending in the left suffix is renamed to the
# right suffix and its value multiplied by the factor. Longest suffix first.
SUFFIX_TO_SI: list[tuple[str, str, float]] = sorted([
    ("_lbf_per_mph2", "_n_per_mps2", LBF_TO_N / MPH_TO_MPS**2),
    ("_lbf_per_mph", "_n_per_mps", LBF_TO_N / MPH_TO_MPS),
    ("_rpm_per_sqrt_ftlb", "_rpm_per_sqrt_nm", KFACTOR_FTLB_TO_NM),
    ("_lb_ft2", "_kg_m2", LBFT2_TO_KGM2),
    ("_kg_per_h", "_g_per_s", KG_PER_H_TO_G_PER_S),
    ("_ftlb", "_nm", FTLB_TO_NM),
    ("_lbf", "_n", LBF_TO_N),
    ("_lb", "_kg", LB_TO_KG),
    ("_mph", "_mps", MPH_TO_MPS),
    ("_kmh", "_mps", KMH_TO_MPS),
    ("_in", "_m", INCH_TO_M),
    ("_psi", "_kpa", PSI_TO_KPA),
    ("_hp", "_kw", HP_TO_KW),
], key=lambda t: -len(t[0]))


@lru_cache(maxsize=4096)
def _si_key(key: str) -> tuple[str, float] | None:
    """(SI key, factor) of a key with a US customary suffix, or None (memoised: a vehicle
    file has ~60 keys and every vehicle build converts them all)."""
    for suffix, si_suffix, factor in SUFFIX_TO_SI:
        if key.endswith(suffix):
            return key[: -len(suffix)] + si_suffix, factor
    return None


def to_si_key(key: str, value):
    """Return (si_key, si_value) for an input key with a US customary suffix.

    Keys without a known customary suffix are returned unchanged. Values may be numbers
    or (nested) lists of numbers.
    """
    hit = _si_key(key) if isinstance(key, str) else None
    if hit is None:
        return key, value
    return hit[0], _scale(value, hit[1])


def _scale(value, factor):
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)):
        return value * factor
    if isinstance(value, list):
        return [_scale(v, factor) for v in value]
    return value
