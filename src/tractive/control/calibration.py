"""Production-style calibration files: shift, lock-up, slip and cylinder-deactivation maps.

A calibration is a TOML file whose keys carry their unit (as in vehicle files)::

    [calibration]
    name = "my-truck-production"
    vehicle = "pickup-v8-5at"            # informational; assess checks the gear count
    description = "how it was made"

    [pedal_map]                          # driver pedal -> engine torque request
    pedal_pct = [0, 25, 50, 75, 100]     # (fraction of the available torque, section 4.4)
    torque_fraction = [0, 0.2, 0.45, 0.7, 1]

    [shift]
    pedal_pct = [0, 25, 50, 75, 100]     # breakpoints of every shift line
    min_time_in_gear_s = 2.0             # no scheduled shift sooner than this after the last one
    min_hysteresis_mph = 1.0             # each downshift line at least this far below its upshift line

    [shift.upshift_mph]                  # or upshift_kmh / upshift_output_rpm (output-shaft speed)
    "1-2" = [8, 12, 17, 22, 30]          # one line per gear pair, non-decreasing in pedal
    [shift.downshift_mph]
    "2-1" = [5, 6, 9, 12, 18]

    [lockup]                             # full lock-up; gears not listed never lock
    pedal_pct = [0, 50, 100]
    [lockup.apply_mph]
    "4" = [38, 42, 80]
    [lockup.release_mph]
    "4" = [34, 38, 75]
    # [slip] with the same layout: controlled (partial) slip

    [deactivation]                       # cylinder deactivation enable conditions (chapter 6)
    gears = [3, 4, 5]
    min_engine_speed_rpm = 1000
    max_engine_speed_rpm = 3000
    min_vehicle_speed_mph = 20
    max_load_fraction = 0.6              # of the deactivated engine's available torque, to enter
    exit_load_fraction = 0.85            # leave above this (hysteresis)
    converter_modes = ["open", "slip", "locked"]
    enter_delay_s = 2.0                  # conditions must hold this long before deactivating
    min_dwell_s = 2.0                    # minimum time in a cylinder mode
    # optional torque no-fly zone: deactivate only below torque_limit_nm at torque_limit_rpm
    # torque_limit_rpm = [1000, 2000, 3000]
    # torque_limit_nm = [150, 220, 200]

Every problem (unknown key, missing gear pair, a line that is not monotonic in pedal, a
downshift line above its upshift line, wrong lengths) is an :class:`InputError` naming
the file, line and field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputError

_LIBRARY = "tractive.control.library"
KMH_PER_MPH = 1.609344
SPEED_UNITS = {"mph": 1.0, "kmh": 1.0 / KMH_PER_MPH}       # -> mph
CONVERTER_MODES = ("open", "slip", "locked")


@dataclass(frozen=True)
class ClutchLines:
    """Apply/release speed lines over pedal per gear (mph, or output rpm before binding)."""

    pedal_pct: np.ndarray
    apply: dict[int, np.ndarray]
    release: dict[int, np.ndarray]

    def apply_at(self, gear: int, pedal: float) -> float:
        line = self.apply.get(gear)
        return math.inf if line is None else float(np.interp(pedal, self.pedal_pct, line))

    def release_at(self, gear: int, pedal: float) -> float:
        line = self.release.get(gear)
        return math.inf if line is None else float(np.interp(pedal, self.pedal_pct, line))


@dataclass(frozen=True)
class DeactivationRules:
    """When the calibration deactivates cylinders (enable conditions and dwell)."""

    gears: tuple[int, ...]
    min_engine_speed_rpm: float = 0.0
    max_engine_speed_rpm: float = math.inf
    min_vehicle_speed_mph: float = 0.0
    max_load_fraction: float = 1.0
    exit_load_fraction: float = 1.0
    converter_modes: tuple[str, ...] = CONVERTER_MODES
    enter_delay_s: float = 0.0
    min_dwell_s: float = 0.0
    torque_limit_rpm: tuple[float, ...] = ()
    torque_limit_nm: tuple[float, ...] = ()

    def torque_limit(self, engine_speed_rpm: float) -> float:
        if not self.torque_limit_rpm:
            return math.inf
        return float(np.interp(engine_speed_rpm, self.torque_limit_rpm, self.torque_limit_nm))


@dataclass(frozen=True)
class Calibration:
    """A shift / lock-up / deactivation calibration. Speed lines are in mph unless
    ``speed_basis`` is ``"output_rpm"`` (then :meth:`bound` converts them for a vehicle)."""

    name: str
    n_gears: int
    shift_pedal_pct: np.ndarray            # (P,)
    upshift: np.ndarray                    # (G-1, P): g -> g+1
    downshift: np.ndarray                  # (G-1, P): g+1 -> g
    min_time_in_gear_s: float
    pedal_map_pedal_pct: np.ndarray
    pedal_map_torque_fraction: np.ndarray
    lockup: ClutchLines | None = None
    slip: ClutchLines | None = None
    deactivation: DeactivationRules | None = None
    min_hysteresis_mph: float = 0.0
    speed_basis: str = "mph"               # mph | output_rpm
    vehicle: str | None = None
    description: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ lines
    def upshift_mph(self, gear: int, pedal: float) -> float:
        """Speed at which gear ``gear`` upshifts to ``gear + 1``."""
        return float(np.interp(pedal, self.shift_pedal_pct, self.upshift[gear - 1]))

    def downshift_mph(self, gear: int, pedal: float) -> float:
        """Speed below which gear ``gear`` downshifts to ``gear - 1``."""
        return float(np.interp(pedal, self.shift_pedal_pct, self.downshift[gear - 2]))

    def pedal_from_fraction(self, torque_fraction: float) -> float:
        """Driver pedal (%) that requests this fraction of the available torque (inverse pedal map)."""
        f = min(max(torque_fraction, 0.0), 1.0)
        return float(np.interp(f, self.pedal_map_torque_fraction, self.pedal_map_pedal_pct))

    def bound(self, output_rpm_per_mph: float | None) -> "Calibration":
        """The calibration with every speed line in vehicle mph (output-shaft rpm converted)."""
        if self.speed_basis == "mph":
            return self
        if output_rpm_per_mph is None or output_rpm_per_mph <= 0:
            raise InputError("output-shaft speed lines need the vehicle's output rpm per mph", file=self.source,
                             field="shift")
        k = 1.0 / output_rpm_per_mph

        def conv(cl):
            if cl is None:
                return None
            return ClutchLines(cl.pedal_pct, {g: v * k for g, v in cl.apply.items()},
                               {g: v * k for g, v in cl.release.items()})
        from dataclasses import replace
        return replace(self, upshift=self.upshift * k, downshift=self.downshift * k, lockup=conv(self.lockup),
                       slip=conv(self.slip), speed_basis="mph", min_hysteresis_mph=self.min_hysteresis_mph)

    def shifted(self, upshift_scale: float = 1.0, downshift_scale: float = 1.0, name: str | None = None) -> "Calibration":
        """A copy with every up (down) shift line scaled, e.g. 1.3 = 30 % later upshifts."""
        from dataclasses import replace
        return replace(self, upshift=self.upshift * upshift_scale, downshift=self.downshift * downshift_scale,
                       name=name or f"{self.name} (upshifts x{upshift_scale:g})")

    def summary(self) -> dict:
        return {"name": self.name, "source": self.source, "gears": self.n_gears,
                "min_time_in_gear_s": self.min_time_in_gear_s,
                "lockup_gears": sorted(self.lockup.apply) if self.lockup else [],
                "slip_gears": sorted(self.slip.apply) if self.slip else [],
                "deactivation_gears": list(self.deactivation.gears) if self.deactivation else []}


# ----------------------------------------------------------------------------- loading
def list_calibrations() -> list[str]:
    """Names of the built-in calibrations (one per built-in vehicle that has one)."""
    return sorted(p.name[:-5] for p in resources.files(_LIBRARY).iterdir() if p.name.endswith(".toml"))


def builtin_calibration_for(vehicle_name: str) -> str | None:
    name = f"{vehicle_name}-production"
    return name if name in list_calibrations() else None


def load_calibration(name_or_path: str | Path) -> Calibration:
    """Load a built-in calibration by name or a calibration TOML by path."""
    p = Path(str(name_or_path))
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise InputError("calibration file not found", file=str(p))
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"cannot read calibration file: {exc}", file=str(p)) from None
        return parse_calibration(text, str(p))
    name = str(name_or_path)
    if name not in list_calibrations():
        raise InputError(f"unknown calibration '{name}'; built-in calibrations: {', '.join(list_calibrations())}",
                         field="calibration")
    return parse_calibration((resources.files(_LIBRARY) / f"{name}.toml").read_text(encoding="utf-8"),
                             f"{name}.toml")


def parse_calibration(text: str, source: str = "<calibration>") -> Calibration:
    """Parse and validate calibration TOML text."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        line = None
        if "(at line" in msg:
            try:
                line = int(msg.split("(at line")[1].split(",")[0])
            except ValueError:
                line = None
        raise InputError(f"malformed TOML: {msg.split(' (at line')[0]}", file=source, row=line, kind="line") from None
    return _Parser(text, source).build(raw)


class _Parser:
    def __init__(self, text: str, source: str):
        self.text = text
        self.source = source

    # -- errors with a line number
    def error(self, msg: str, path: tuple[str, ...]):
        raise InputError(msg, file=self.source, row=find_line(self.text, path), field=".".join(path), kind="line")

    def table(self, raw: dict, path: tuple[str, ...], allowed: set[str], required: bool = False) -> dict | None:
        d = raw
        for k in path:
            if not isinstance(d, dict) or k not in d:
                if required:
                    self.error("required table is missing", path)
                return None
            d = d[k]
        if not isinstance(d, dict):
            self.error("expected a table", path)
        for k in d:
            if k not in allowed:
                self.error(f"unknown key '{k}' (keys carry their unit, e.g. min_time_in_gear_s; allowed here: "
                           f"{', '.join(sorted(allowed))})", path + (k,))
        return d

    def number(self, d: dict, path: tuple[str, ...], default=None, lo=None, hi=None) -> float:
        key = path[-1]
        if key not in d:
            if default is None:
                self.error("required key is missing", path)
            return float(default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            self.error(f"expected a finite number, found {v!r}", path)
        if lo is not None and v < lo or hi is not None and v > hi:
            self.error(f"{v!r} is outside {lo if lo is not None else '-inf'}..{hi if hi is not None else 'inf'}", path)
        return float(v)

    def numbers(self, d: dict, path: tuple[str, ...], n: int | None = None, lo: float | None = None) -> np.ndarray:
        key = path[-1]
        if key not in d:
            self.error("required key is missing", path)
        v = d[key]
        if not isinstance(v, list) or not v or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                    or not math.isfinite(x) for x in v):
            self.error(f"expected a non-empty array of finite numbers, found {v!r}", path)
        if n is not None and len(v) != n:
            self.error(f"has {len(v)} values but the pedal breakpoints have {n}", path)
        a = np.asarray(v, float)
        if lo is not None and np.any(a < lo):
            self.error(f"values must be >= {lo:g}, found {a.min():g}", path)
        return a

    def pedal_axis(self, d: dict, path: tuple[str, ...]) -> np.ndarray:
        p = self.numbers(d, path)
        if p[0] != 0 or p[-1] != 100 or np.any(np.diff(p) <= 0):
            self.error("pedal breakpoints must increase strictly from 0 to 100 %", path)
        return p

    def non_decreasing(self, line: np.ndarray, path: tuple[str, ...], what: str):
        if np.any(np.diff(line) < 0):
            self.error(f"{what} line is not monotonic: it must not decrease with pedal (found {line.tolist()})", path)

    # -- sections
    def build(self, raw: dict) -> Calibration:
        for k in raw:
            if k not in ("calibration", "pedal_map", "shift", "lockup", "slip", "deactivation"):
                self.error(f"unknown table '{k}' (expected calibration, pedal_map, shift, lockup, slip, deactivation)",
                           (k,))
        head = self.table(raw, ("calibration",), {"name", "vehicle", "description"}) or {}
        name = str(head.get("name", Path(self.source).stem))
        pm = self.table(raw, ("pedal_map",), {"pedal_pct", "torque_fraction"})
        if pm is None:
            pm_p, pm_f = np.array([0.0, 100.0]), np.array([0.0, 1.0])
        else:
            pm_p = self.pedal_axis(pm, ("pedal_map", "pedal_pct"))
            pm_f = self.numbers(pm, ("pedal_map", "torque_fraction"), pm_p.size, lo=0.0)
            if pm_f[0] != 0 or pm_f[-1] != 1 or np.any(np.diff(pm_f) <= 0):
                self.error("torque fraction must increase strictly from 0 at 0 % pedal to 1 at 100 %",
                           ("pedal_map", "torque_fraction"))
        up, down, basis, pedal, n_gears, sh = self.shift(raw)
        min_t = self.number(sh, ("shift", "min_time_in_gear_s"), 0.0, lo=0.0, hi=60.0)
        hyst = self.number(sh, ("shift", "min_hysteresis_mph"), 0.0, lo=0.0, hi=30.0)
        scale = 1.0 if basis in SPEED_UNITS else 0.0     # output-shaft rpm lines: checked once bound
        for i in range(n_gears - 1):
            gap = up[i] - down[i]
            need = hyst * scale
            if np.any(gap < need - 1e-9) or np.any(gap <= 0):
                j = int(np.argmin(gap))
                self.error(f"downshift line {i + 2}-{i + 1} ({down[i][j]:g}) is not below its upshift line "
                           f"{i + 1}-{i + 2} ({up[i][j]:g}) at {pedal[j]:g} % pedal"
                           + (f" by the {hyst:g} mph hysteresis" if need > 0 else ""),
                           ("shift", f"downshift_{basis}", f"{i + 2}-{i + 1}"))
        lock = self.clutch(raw, "lockup", basis, n_gears)
        slip = self.clutch(raw, "slip", basis, n_gears)
        deact = self.deactivation(raw, n_gears)
        return Calibration(name=name, n_gears=n_gears, shift_pedal_pct=pedal, upshift=up, downshift=down,
                           min_time_in_gear_s=min_t, pedal_map_pedal_pct=pm_p, pedal_map_torque_fraction=pm_f,
                           lockup=lock, slip=slip, deactivation=deact, min_hysteresis_mph=hyst,
                           speed_basis="mph" if basis in SPEED_UNITS else "output_rpm",
                           vehicle=head.get("vehicle"), description=str(head.get("description", "")),
                           source=self.source)

    def _basis(self, d: dict, section: tuple[str, ...], stems: tuple[str, ...]) -> str:
        found = set()
        for k in d:
            for stem in stems:
                if k.startswith(stem + "_"):
                    found.add(k[len(stem) + 1:])
        if not found:
            self.error(f"missing {stems[0]} lines (expected e.g. [{'.'.join(section)}.{stems[0]}_mph])",
                       section)
        if len(found) > 1:
            self.error(f"mixed speed units {sorted(found)}: use one of mph, kmh, output_rpm", section)
        return found.pop()

    def shift(self, raw: dict):
        keys = {"pedal_pct", "min_time_in_gear_s", "min_hysteresis_mph"}
        keys |= {f"{k}_{u}" for k in ("upshift", "downshift") for u in ("mph", "kmh", "output_rpm")}
        sh = self.table(raw, ("shift",), keys, required=True)
        pedal = self.pedal_axis(sh, ("shift", "pedal_pct"))
        basis = self._basis(sh, ("shift",), ("upshift", "downshift"))
        f = SPEED_UNITS.get(basis, 1.0)
        lines = {}
        for kind in ("upshift", "downshift"):
            key = f"{kind}_{basis}"
            tab = self.table(raw, ("shift", key), set(sh.get(key, {}) if isinstance(sh.get(key), dict) else ()),
                             required=True)
            lines[kind] = {}
            for pair, v in tab.items():
                path = ("shift", key, pair)
                try:
                    a, b = (int(x) for x in pair.split("-"))
                except ValueError:
                    self.error(f"gear pair '{pair}' must be written \"g-h\", e.g. \"1-2\"", path)
                if (kind == "upshift" and b != a + 1) or (kind == "downshift" and b != a - 1) or min(a, b) < 1:
                    want = f"{a}-{a + 1}" if kind == "upshift" else f"{a}-{a - 1}"
                    self.error(f"an {kind} pair is one gear {'up' if kind == 'upshift' else 'down'} "
                               f"(e.g. \"{want}\"), found \"{pair}\"", path)
                line = self.numbers(tab, path, pedal.size, lo=0.0) * f
                self.non_decreasing(line, path, kind)
                lines[kind][min(a, b)] = line
        n_gears = max(max(lines["upshift"], default=0), max(lines["downshift"], default=0)) + 1
        if n_gears < 2:
            self.error("at least one gear pair is needed", ("shift", f"upshift_{basis}"))
        for kind, sep in (("upshift", lambda g: f"{g}-{g + 1}"), ("downshift", lambda g: f"{g + 1}-{g}")):
            for g in range(1, n_gears):
                if g not in lines[kind]:
                    self.error(f"missing gear pair \"{sep(g)}\" ({kind} lines must cover every pair 1..{n_gears})",
                               ("shift", f"{kind}_{basis}"))
        up = np.array([lines["upshift"][g] for g in range(1, n_gears)])
        down = np.array([lines["downshift"][g] for g in range(1, n_gears)])
        return up, down, basis, pedal, n_gears, sh

    def clutch(self, raw: dict, section: str, shift_basis: str, n_gears: int) -> ClutchLines | None:
        keys = {"pedal_pct"} | {f"{k}_{u}" for k in ("apply", "release") for u in ("mph", "kmh", "output_rpm")}
        d = self.table(raw, (section,), keys)
        if d is None:
            return None
        pedal = self.pedal_axis(d, (section, "pedal_pct"))
        basis = self._basis(d, (section,), ("apply", "release"))
        if (basis == "output_rpm") != (shift_basis == "output_rpm"):
            self.error("use the same speed basis (vehicle speed or output_rpm) as the shift lines", (section,))
        f = SPEED_UNITS.get(basis, 1.0)
        out = {}
        for kind in ("apply", "release"):
            key = f"{kind}_{basis}"
            if key not in d:
                self.error(f"missing {key} lines", (section, key))
            tab = self.table(raw, (section, key), set(d[key]) if isinstance(d[key], dict) else set(), required=True)
            out[kind] = {}
            for gs, v in tab.items():
                path = (section, key, gs)
                try:
                    g = int(gs)
                except ValueError:
                    self.error(f"expected a gear number, found '{gs}'", path)
                if not 1 <= g <= n_gears:
                    self.error(f"gear {g} does not exist (the shift lines cover gears 1..{n_gears})", path)
                line = self.numbers(tab, path, pedal.size, lo=0.0) * f
                self.non_decreasing(line, path, kind)
                out[kind][g] = line
        for g in out["apply"]:
            if g not in out["release"]:
                self.error(f"gear {g} has an apply line but no release line", (section, f"release_{basis}"))
            if np.any(out["release"][g] > out["apply"][g]):
                self.error(f"release line of gear {g} is above its apply line", (section, f"release_{basis}", str(g)))
        for g in out["release"]:
            if g not in out["apply"]:
                self.error(f"gear {g} has a release line but no apply line", (section, f"apply_{basis}"))
        return ClutchLines(pedal, out["apply"], out["release"])

    def deactivation(self, raw: dict, n_gears: int) -> DeactivationRules | None:
        keys = {"gears", "min_engine_speed_rpm", "max_engine_speed_rpm", "min_vehicle_speed_mph", "max_load_fraction",
                "exit_load_fraction", "converter_modes", "enter_delay_s", "min_dwell_s", "torque_limit_rpm",
                "torque_limit_nm", "enabled"}
        d = self.table(raw, ("deactivation",), keys)
        if d is None or d.get("enabled", True) is False:
            return None
        sec = "deactivation"
        gears = d.get("gears")
        if not isinstance(gears, list) or not gears or any(not isinstance(g, int) or isinstance(g, bool)
                                                           or not 1 <= g <= n_gears for g in gears):
            self.error(f"expected a list of gears within 1..{n_gears}, found {gears!r}", (sec, "gears"))
        modes = d.get("converter_modes", list(CONVERTER_MODES))
        if not isinstance(modes, list) or any(m not in CONVERTER_MODES for m in modes):
            self.error(f"expected converter modes from {list(CONVERTER_MODES)}, found {modes!r}", (sec, "converter_modes"))
        lo_rpm = self.number(d, (sec, "min_engine_speed_rpm"), 0.0, lo=0.0)
        hi_rpm = self.number(d, (sec, "max_engine_speed_rpm"), 1e9, lo=0.0)
        if hi_rpm <= lo_rpm:
            self.error("max engine speed must be above the minimum", (sec, "max_engine_speed_rpm"))
        enter = self.number(d, (sec, "max_load_fraction"), 1.0, lo=0.0, hi=1.0)
        leave = self.number(d, (sec, "exit_load_fraction"), max(enter, 1.0) if "max_load_fraction" not in d
                            else enter, lo=0.0, hi=1.0)
        if leave < enter:
            self.error("exit load fraction must not be below the entry load fraction (hysteresis)",
                       (sec, "exit_load_fraction"))
        lim_rpm, lim_nm = (), ()
        if "torque_limit_rpm" in d or "torque_limit_nm" in d:
            r = self.numbers(d, (sec, "torque_limit_rpm"), lo=0.0)
            if np.any(np.diff(r) <= 0):
                self.error("engine speeds must increase strictly", (sec, "torque_limit_rpm"))
            lim_rpm, lim_nm = tuple(r), tuple(self.numbers(d, (sec, "torque_limit_nm"), r.size))
        return DeactivationRules(
            gears=tuple(gears), min_engine_speed_rpm=lo_rpm, max_engine_speed_rpm=hi_rpm,
            min_vehicle_speed_mph=self.number(d, (sec, "min_vehicle_speed_mph"), 0.0, lo=0.0),
            max_load_fraction=enter, exit_load_fraction=leave, converter_modes=tuple(modes),
            enter_delay_s=self.number(d, (sec, "enter_delay_s"), 0.0, lo=0.0, hi=600.0),
            min_dwell_s=self.number(d, (sec, "min_dwell_s"), 0.0, lo=0.0, hi=600.0),
            torque_limit_rpm=lim_rpm, torque_limit_nm=lim_nm)


def find_line(text: str, path: tuple[str, ...]) -> int | None:
    """Line of ``key`` (path[-1]) in table path[:-1], else of the table header, else of
    the parent key (inline tables); best effort."""
    if not path:
        return None
    lines = text.splitlines()

    def header(tab):
        for i, line in enumerate(lines, start=1):
            s = line.split("#", 1)[0].strip()
            if s.startswith("[") and s.endswith("]"):
                parts = [p.strip().strip('"') for p in s.strip("[]").split(".")]
                if parts == list(tab):
                    return i
        return None

    def key_in(tab, key):
        current: list[str] = []
        for i, line in enumerate(lines, start=1):
            s = line.split("#", 1)[0].strip()
            if s.startswith("[") and s.endswith("]"):
                current = [p.strip().strip('"') for p in s.strip("[]").split(".")]
                continue
            if current == list(tab) and "=" in s and s.split("=", 1)[0].strip().strip('"') == key:
                return i
        return None

    for cut in range(len(path), 0, -1):
        tab, key = path[:cut - 1], path[cut - 1]
        hit = key_in(tab, key) or header(path[:cut])
        if hit:
            return hit
    return None


# ----------------------------------------------------------------------------- writing
def to_toml(cal: Calibration) -> str:
    """The calibration as TOML text in the documented format (vehicle speeds in mph)."""
    def arr(a):
        return "[" + ", ".join(f"{float(x):.6g}" for x in a) + "]"

    out = ["[calibration]", f"name = {_q(cal.name)}"]
    if cal.vehicle:
        out.append(f"vehicle = {_q(cal.vehicle)}")
    if cal.description:
        out.append(f"description = {_q(cal.description)}")
    out += ["", "[pedal_map]", f"pedal_pct = {arr(cal.pedal_map_pedal_pct)}",
            f"torque_fraction = {arr(cal.pedal_map_torque_fraction)}", "",
            "[shift]", f"pedal_pct = {arr(cal.shift_pedal_pct)}",
            f"min_time_in_gear_s = {cal.min_time_in_gear_s:g}", f"min_hysteresis_mph = {cal.min_hysteresis_mph:g}",
            "", "[shift.upshift_mph]"]
    u = "mph" if cal.speed_basis == "mph" else "output_rpm"
    if u != "mph":
        out[-1] = "[shift.upshift_output_rpm]"
    out += [f'"{g}-{g + 1}" = {arr(cal.upshift[g - 1])}' for g in range(1, cal.n_gears)]
    out += ["", f"[shift.downshift_{u}]"]
    out += [f'"{g + 1}-{g}" = {arr(cal.downshift[g - 1])}' for g in range(1, cal.n_gears)]
    for sec, cl in (("lockup", cal.lockup), ("slip", cal.slip)):
        if cl is None or not cl.apply:
            continue
        out += ["", f"[{sec}]", f"pedal_pct = {arr(cl.pedal_pct)}", "", f"[{sec}.apply_{u}]"]
        out += [f'"{g}" = {arr(v)}' for g, v in sorted(cl.apply.items())]
        out += ["", f"[{sec}.release_{u}]"]
        out += [f'"{g}" = {arr(v)}' for g, v in sorted(cl.release.items())]
    d = cal.deactivation
    if d is not None:
        out += ["", "[deactivation]", f"gears = [{', '.join(str(g) for g in d.gears)}]",
                f"min_engine_speed_rpm = {d.min_engine_speed_rpm:g}"]
        if math.isfinite(d.max_engine_speed_rpm) and d.max_engine_speed_rpm < 1e9:
            out.append(f"max_engine_speed_rpm = {d.max_engine_speed_rpm:g}")
        out += [f"min_vehicle_speed_mph = {d.min_vehicle_speed_mph:g}", f"max_load_fraction = {d.max_load_fraction:g}",
                f"exit_load_fraction = {d.exit_load_fraction:g}",
                "converter_modes = [" + ", ".join(_q(m) for m in d.converter_modes) + "]",
                f"enter_delay_s = {d.enter_delay_s:g}", f"min_dwell_s = {d.min_dwell_s:g}"]
        if d.torque_limit_rpm:
            out += [f"torque_limit_rpm = {arr(d.torque_limit_rpm)}", f"torque_limit_nm = {arr(d.torque_limit_nm)}"]
    return "\n".join(out) + "\n"


def _q(s: str) -> str:
    return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_calibration(cal: Calibration, path: str | Path) -> Path:
    """Write ``cal`` to ``path`` atomically (temporary file, then rename); never overwrites."""
    from ..report.output import write_text
    p = Path(path)
    if p.exists():
        raise InputError("output file exists; choose another name or remove it first", file=str(p))
    text = to_toml(cal)
    parse_calibration(text, str(p))           # what we write must load back
    write_text(p, text, exclusive=True)
    return p


def from_schedule(schedule, vehicle_name: str | None = None, min_time_in_gear_s: float = 1.5,
                  name: str | None = None, description: str = "",
                  min_hysteresis_mph: float | None = None) -> Calibration:
    """A calibration from a :class:`tractive.studies.schedule.ShiftSchedule` (identity pedal map:
    the schedule's pedal is the fraction of available torque, section 5.2).

    A shift schedule's lines alone are not a calibration a transmission can run: a production
    calibration always holds a gear for a minimum time after a shift and keeps each downshift
    line a hysteresis below its upshift line, or the controller hunts between gears whenever
    the pedal or the speed crosses a line back and forth. The extracted calibration gets the
    same minimum time in gear as the built-in production-like calibrations (1.5 s,
    :func:`tractive.control.production.production_like`) and the schedule fit's own
    hysteresis (:data:`tractive.studies.schedule.HYSTERESIS_MPH`), kept after the lines are
    made monotonic in pedal; both are written to the file and can be edited there.
    """
    if min_hysteresis_mph is None:
        from ..studies.schedule import HYSTERESIS_MPH
        min_hysteresis_mph = HYSTERESIS_MPH
    p = np.asarray(schedule.pedal_pct, float)
    if p[0] != 0 or p[-1] != 100:
        raise ValueError("schedule pedal breakpoints must span 0..100 %")
    lock = None
    if schedule.lock_on_mph:
        lock = ClutchLines(np.array([0.0, 100.0]),
                           {g: np.full(2, v) for g, v in schedule.lock_on_mph.items()},
                           {g: np.full(2, schedule.lock_off_mph.get(g, v)) for g, v in schedule.lock_on_mph.items()})
    up = np.maximum.accumulate(np.asarray(schedule.upshift_mph, float), axis=1).round(2)  # never decreases with pedal
    down = np.maximum.accumulate(np.asarray(schedule.downshift_mph, float), axis=1).round(2)
    down = np.maximum(np.minimum(down, up - max(min_hysteresis_mph, 0.01)), 0.0).round(2)
    return Calibration(name=name or f"{vehicle_name or 'vehicle'}-from-dp", n_gears=schedule.n_gears,
                       shift_pedal_pct=p, upshift=up, downshift=down,
                       min_time_in_gear_s=min_time_in_gear_s, min_hysteresis_mph=min_hysteresis_mph,
                       pedal_map_pedal_pct=np.array([0.0, 100.0]), pedal_map_torque_fraction=np.array([0.0, 1.0]),
                       lockup=lock, vehicle=vehicle_name, description=description)
