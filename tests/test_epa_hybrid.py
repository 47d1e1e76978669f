"""EPA records of hybrids and CVTs (issue 14): which hybrids a record allows to describe, the
P2 description from class defaults, the status of the rest, charge-sustaining predictions and
the separate hybrid and CVT figures of ``epa compare``.

The CLI test predicts a small subset of the calibration file (one P2 hybrid, one plug-in, one
power-split hybrid, one conventional CVT) and skips when the shared data are absent.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from conftest import epa_record, run_cli
from tractive.epa import builder
from tractive.epa.builder import Assumptions, build_testcar_vehicle, hybrid_architecture, vehicle_dict
from tractive.epa.predict import HYBRID_P2, predict_record
from tractive.epa.testcar import TestCarRecord, configurations, read_testcar
from tractive.units import RPM_TO_RADPS

from test_epa import CALIBRATION, needs_epa


#: a compact hybrid's record fields (1.6 L, 6 gears) over the shared factory's sedan
COMPACT = dict(displacement_l=1.6, rated_hp=104.0, gears=6.0, etw_lb=3375.0, axle_ratio=3.05, nv_ratio=32.5,
               a_lbf=20.0, c_lbf_per_mph2=0.015)


def record(**over) -> TestCarRecord:
    return epa_record(**{**COMPACT, **over})


HEV_EXCLUSION = "hybrid: city 61.4 mpg >= highway 55.0 mpg"
PLUG_IN_EXCLUSION = "hybrid: vehicle has charge-depleting or electricity tests (plug-in)"


def test_architecture_from_what_the_record_gives():
    assert hybrid_architecture(record()) == ""
    assert hybrid_architecture(record(exclusion=HEV_EXCLUSION)) == builder.P2
    dct = "Automated Manual- Selectable (e.g. Automated Manual with paddles)"
    assert hybrid_architecture(record(exclusion=HEV_EXCLUSION, transmission=dct)) == builder.P2
    assert hybrid_architecture(record(exclusion=HEV_EXCLUSION, transmission="Continuously Variable",
                                      gears=1.0)) == builder.POWER_SPLIT
    assert hybrid_architecture(record(exclusion=PLUG_IN_EXCLUSION)) == builder.PLUG_IN
    # a plug-in name wins over the gearbox, even without charge-depleting tests in the file
    assert hybrid_architecture(record(exclusion="hybrid: model name 'X PHEV'", model="X PHEV")) == builder.PLUG_IN
    assert hybrid_architecture(record(exclusion=HEV_EXCLUSION, transmission="Manual")) == builder.OTHER_HYBRID


def test_p2_description_uses_the_class_defaults():
    a = Assumptions()
    raw = vehicle_dict(record(exclusion=HEV_EXCLUSION), a)
    assert raw["gearbox"]["kind"] == "amt" and "converter" not in raw       # the motor replaces the converter
    assert len(raw["gearbox"]["ratios"]) == 6
    v = build_testcar_vehicle(record(exclusion=HEV_EXCLUSION), a)
    m, b = v.electric.motor, v.electric.battery
    assert m.max_power_w == pytest.approx(a.hybrid_motor_kw * 1e3)
    # peak torque up to the base speed, then constant power
    assert m.max_torque_nm * a.hybrid_motor_base_rpm * RPM_TO_RADPS == pytest.approx(m.max_power_w)
    assert float(m.torque_limit_nm(4000.0)) == pytest.approx(m.max_power_w / (4000.0 * RPM_TO_RADPS))
    # battery energy at the initial charge's voltage is the class default
    kwh = b.capacity_ah * float(b.ocv(v.electric.soc_initial)) / 1e3
    assert kwh == pytest.approx(a.hybrid_battery_kwh)
    assert b.max_discharge_w >= m.max_power_w
    # a bigger battery of the same cells has proportionally lower resistance
    big = build_testcar_vehicle(record(exclusion=HEV_EXCLUSION), Assumptions(hybrid_battery_kwh=3.0)).electric.battery
    assert big.resistance(0.6) == pytest.approx(b.resistance(0.6) / 2.0)
    # engine-off accessories: the alternator's electrical load through the DC/DC
    assert v.electric.electric_accessory_w == pytest.approx(a.alternator_current_a * 14.0 / a.hybrid_dcdc_efficiency)
    # the conventional description of the same record is unchanged by the hybrid code
    conv = vehicle_dict(record(), a)
    assert conv["gearbox"]["kind"] == "automatic" and "converter" in conv and "hybrid" not in conv


def test_cvt_record_is_a_first_class_cvt():
    a = Assumptions()
    raw = vehicle_dict(record(transmission="Continuously Variable", gears=1.0), a)
    g = raw["gearbox"]
    assert g["kind"] == "cvt" and "cvt" in g and not g.get("ratios")
    assert g["cvt"]["ratio_max"] / g["cvt"]["ratio_min"] == pytest.approx(a.cvt_spread)
    v = build_testcar_vehicle(record(transmission="Continuously Variable", gears=1.0), a)
    assert v.gearbox.ratio_rate_per_s == pytest.approx(builder.cvt_ratio_rate_per_s(a))
    # the rate limit moves the builder's grid by cvt_max_shift ratios per 1 s step
    assert v.gearbox.max_grid_steps(1.0) == a.cvt_max_shift
    assert builder.rules_for(v, a).max_shift == a.cvt_max_shift
    # the pump loss: the builder's CVT spin loss, applied at the input shaft
    assert v.gearbox.spin_loss_nm == pytest.approx(a.spin_loss_nm_cvt)


@pytest.mark.parametrize("over, needle", [
    (dict(exclusion=PLUG_IN_EXCLUSION), "unsupported: plug-in hybrid"),
    (dict(exclusion=HEV_EXCLUSION, transmission="Continuously Variable", gears=1.0),
     "unsupported: power-split / two-motor (e-CVT) hybrid"),
    (dict(exclusion=HEV_EXCLUSION, transmission="Manual"), "unsupported: hybrid with a Manual transmission"),
])
def test_records_that_cannot_be_described_get_a_status_with_a_reason(over, needle):
    row = predict_record(record(**over))
    assert row["status"].startswith(needle), row["status"]
    assert len(row["status"]) > len(needle) + 10                 # a reason follows
    assert not any(k.startswith(("pred_", "soc_")) for k in row)
    with pytest.raises(Exception, match="unsupported"):
        vehicle_dict(record(**over))


def test_without_hybrids_a_p2_record_is_skipped_as_before():
    row = predict_record(record(exclusion=HEV_EXCLUSION), hybrids=False)
    assert row["status"] == f"skipped: {HEV_EXCLUSION}"


# ----------------------------------------------------------------------------- calibration file
@pytest.fixture(scope="module")
def hybrid_subset(tmp_path_factory):
    """One P2 hybrid with all three cycles measured, one plug-in, one power-split hybrid and one
    conventional CVT of the calibration file, with the published columns."""
    if not CALIBRATION.exists():
        pytest.skip(f"EPA Test Car List not found at {CALIBRATION} (shared data absent)")
    import pandas as pd
    recs = configurations(read_testcar(CALIBRATION))
    p2 = next(r for r in recs if hybrid_architecture(r) == builder.P2
              and all(np.isfinite(x) for x in (r.warm_udds_mpg, r.hwy_mpg, r.us06_mpg)))
    plug = next(r for r in recs if hybrid_architecture(r) == builder.PLUG_IN)
    split = next(r for r in recs if hybrid_architecture(r) == builder.POWER_SPLIT)
    cvt = next(r for r in recs if not r.exclusion and builder.transmission_family(r.transmission) == "cvt"
               and np.isfinite(r.warm_udds_mpg) and np.isfinite(r.hwy_mpg))
    pick = {"p2": p2, "plug": plug, "split": split, "cvt": cvt}
    keys = {r.key for r in pick.values()}
    df = pd.read_csv(CALIBRATION, encoding="utf-8-sig", dtype={"Test Vehicle ID": str})
    sub = df[[(v, c) in keys for v, c in zip(df["Test Vehicle ID"], df["Test Veh Configuration #"])]]
    path = tmp_path_factory.mktemp("epa-hybrid") / "hybrids.csv"
    sub.to_csv(path, index=False, encoding="utf-8-sig")
    return path, pick


def _no_nan(text: str):
    def bad(c):
        raise AssertionError(f"non-finite number {c} in JSON")
    return json.loads(text, parse_constant=bad)


@needs_epa
def test_cli_predicts_hybrids_charge_sustaining_and_compare_reports_them_apart(hybrid_subset, tmp_path):
    path, pick = hybrid_subset
    out = tmp_path / "pred.csv"
    p = run_cli("epa", "predict", "--testcar", str(path), "--out", str(out), "--jobs", "2", "-q", timeout=900)
    assert p.returncode == 0, p.stderr
    assert "2 predicted, 2 unsupported, 0 skipped" in p.stderr, p.stderr
    text = out.read_text(encoding="utf-8")
    assert "nan" not in text.lower() and "inf" not in text.lower().replace("infeasible", "")
    rows = {(r["Test Vehicle ID"], int(r["Test Veh Configuration #"])): r for r in csv.DictReader(text.splitlines())}
    h = rows[pick["p2"].key]
    assert h["status"].startswith("ok; P2 hybrid"), h["status"]
    assert h["powertrain"] == HYBRID_P2
    z0 = float(h["soc_start"])
    for cyc in ("udds", "hwy", "us06"):
        assert 0 < float(h[f"pred_{cyc}_mpg"]) < 200
        assert abs(float(h[f"soc_end_{cyc}"]) - z0) <= 0.005 * z0, (cyc, h[f"soc_end_{cyc}"], z0)   # charge sustained
    # a hybrid's city fuel economy is at least its highway's x 0.85 (a conventional car's is ~0.7)
    assert float(h["pred_udds_mpg"]) > 0.85 * float(h["pred_hwy_mpg"])
    assert rows[pick["plug"].key]["status"].startswith("unsupported: plug-in hybrid")
    assert rows[pick["split"].key]["status"].startswith("unsupported: power-split")
    c = rows[pick["cvt"].key]
    assert c["status"] == "ok" and c["powertrain"] == "conventional" and c["family"] == "cvt"
    assert c["soc_start"] == "" and c["soc_end_udds"] == ""

    p = run_cli("epa", "compare", str(out), str(path), "--json")
    assert p.returncode == 0, p.stderr
    stats = _no_nan(p.stdout)
    # the hybrid's figures, recomputed from the predictions file and the measurements
    r = pick["p2"]
    for cyc, meas in (("udds", r.warm_udds_mpg), ("hwy", r.hwy_mpg), ("us06", r.us06_mpg)):
        err = 100.0 * (float(h[f"pred_{cyc}_mpg"]) - meas) / meas
        s = stats["hybrid"][cyc]
        assert s["n"] == 1
        assert s["median_abs_pct"] == pytest.approx(abs(err), abs=0.01)
        assert s["median_bias_pct"] == pytest.approx(err, abs=0.01)
    (hr,) = stats["hybrid_rows"]
    assert (hr["vehicle_id"], hr["config"]) == r.key
    assert hr["pred_udds_mpg"] == pytest.approx(float(h["pred_udds_mpg"]))
    assert hr["meas_udds_mpg"] == pytest.approx(r.warm_udds_mpg, abs=1e-3)
    # the hybrid is in none of the conventional groups; the CVT is, and in its own section
    assert stats["overall"]["udds"]["n"] == 1
    assert stats["cvt"]["udds"]["n"] == 1 and set(stats["by_family"]) == {"cvt"}
    cm = r_cvt = pick["cvt"]
    e_cvt = 100.0 * (float(c["pred_hwy_mpg"]) - r_cvt.hwy_mpg) / r_cvt.hwy_mpg
    assert stats["cvt"]["hwy"]["median_bias_pct"] == pytest.approx(e_cvt, abs=0.01), cm.key
    assert stats["coverage"] == {"predicted_conventional": 1, "predicted_hybrid": 1,
                                 "unsupported": {"plug-in hybrid": 1, "power-split / two-motor": 1}, "skipped": 0}
    # the table has its own hybrid row and the coverage line
    p = run_cli("epa", "compare", str(out), str(path))
    assert p.returncode == 0, p.stderr
    assert "hybrid (P2)" in p.stdout and "of which cvt" in p.stdout
    assert "1 hybrid (P2) configurations predicted" in " ".join(p.stdout.split())
    assert not math.isnan(stats["hybrid"]["udds"]["p90_abs_pct"])


def test_compare_keeps_hybrids_out_of_the_conventional_groups_and_reads_old_files():
    """A P2 row counts only in the hybrid section; a file from before the hybrids (no
    ``powertrain`` column) still scores its conventional rows; coverage names every row."""
    import pandas as pd

    from tractive.epa.compare import comparison_table, coverage, error_statistics
    from tractive.epa.testcar import CONFIG, VEHICLE_ID
    meas = pd.DataFrame({VEHICLE_ID: ["C", "H", "P"], CONFIG: [0, 0, 0], "exclusion": ["", HEV_EXCLUSION,
                                                                                      PLUG_IN_EXCLUSION],
                         "meas_udds_mpg": [30.0, 60.0, 40.0], "meas_hwy_mpg": [40.0, 55.0, 45.0],
                         "meas_us06_mpg": [np.nan] * 3, "vehicle_type": ["Car"] * 3, "transmission": ["Automatic"] * 3})
    pred = pd.DataFrame({VEHICLE_ID: ["C", "H", "P"], CONFIG: [0, 0, 0], "pred_udds_mpg": [33.0, 57.0, np.nan],
                         "pred_hwy_mpg": [38.0, 60.5, np.nan], "pred_us06_mpg": [np.nan] * 3,
                         "status": ["ok", "ok; P2 hybrid", "unsupported: plug-in hybrid (x): y"],
                         "powertrain": ["conventional", HYBRID_P2, ""], "family": ["automatic"] * 3})
    st = error_statistics(comparison_table(pred, meas))
    assert st["overall"]["udds"]["n"] == 1 and st["overall"]["udds"]["median_bias_pct"] == pytest.approx(10.0)
    assert st["hybrid"]["udds"]["median_bias_pct"] == pytest.approx(-5.0)
    assert st["hybrid"]["hwy"]["median_bias_pct"] == pytest.approx(10.0)
    assert st["by_family"]["automatic"]["udds"]["n"] == 1          # the hybrid is not an automatic here
    assert st["cvt"]["udds"]["n"] == 0 and st["cvt"]["udds"]["median_abs_pct"] is None
    assert coverage(comparison_table(pred, meas)) == {"predicted_conventional": 1, "predicted_hybrid": 1,
                                                      "unsupported": {"plug-in hybrid": 1}, "skipped": 0}
    # an old file: no powertrain column; its (ok-looking) hybrid row must not enter any group
    old = pred.drop(columns=["powertrain"]).assign(status=["ok", "ok", "skipped: hybrid: x"])
    st = error_statistics(comparison_table(old, meas))
    assert st["overall"]["udds"]["n"] == 1 and st["hybrid"]["udds"]["n"] == 0
