"""`gearcan calibrate`: the Subaru log's six gears within 1 % of its README plateaus, the plant's ratios within
0.5 % from a recorded suite, "unknown" for a gear the log never shows, and the numeric core on synthetic arrays."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from tools_paths import DEMO_CFG, SUBARU_CFG

from gearcan.cli import main as cli_main
from gearcan.config.vehicle import load_vehicle
from gearcan.sim import simulate
from gearcan.tools.calibrate import Prior, calibrate

README_RPM_PER_KMH = [114.4, 70.21, 47.81, 35.70, 30.47, 23.69]


def test_subaru_six_gears_within_1_percent(subaru_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "subaru.yaml"
    report = tmp_path / "r.json"
    argv = ["calibrate", str(subaru_log), "--config", str(SUBARU_CFG), "--gears", "6", "--ignore-prior-ratios"]
    assert cli_main([*argv, "-o", str(out), "--report", str(report)]) == 0
    r = json.loads(report.read_text())
    assert r["forward_gears"] == 6 and r["unknown"] == []
    v = load_vehicle(out)  # the written file loads as it is
    r_tire = v.tire_radius_m
    for g, want in zip(v.gears, README_RPM_PER_KMH, strict=True):
        want_tau = 60.0 / (3.6 * 2 * math.pi * r_tire * want)
        assert abs(g.tau / want_tau - 1) < 0.01, (g.location, g.tau, want_tau)
    print("Subaru rpm/km/h:", [g["rpm_per_kmh"] for g in r["gears"]])


def test_subaru_uncalibrated_torque_is_flagged_unknown(subaru_log: Path, tmp_path: Path) -> None:
    report = tmp_path / "r.json"
    cli_main(["calibrate", str(subaru_log), "--config", str(SUBARU_CFG), "--fit-torque", "--report", str(report)])
    r = json.loads(report.read_text())
    assert r["torque"]["status"] == "unknown" and r["torque"]["note"]
    assert all(g["kb_status"] == "default" for g in r["gears"])


def _plant_taus_as_measured() -> dict[int, float]:
    """The plant's ratios as gearcan measures them: the ABS reports speed with its own radius, the config converts
    with the vehicle file's, so the measured omega_w is scaled by abs_radius / tire_radius."""
    meta = simulate("upshift-1-5").meta
    f = (
        meta["abs_radius_m"]
        / load_vehicle(Path(DEMO_CFG).parent / "vehicles" / "opel-astra-1.7cdti.yaml").tire_radius_m
    )
    return {int(k): abs(v) * f for k, v in meta["taus"].items()}


def test_plant_ratios_within_half_percent_from_a_recorded_suite(tmp_path: Path) -> None:
    log = tmp_path / "quick.log"
    assert cli_main(["sim", "--suite", "quick", "--record", str(log), "--dry-run"]) == 0
    assert log.with_name("quick.truth.csv").is_file()
    report = tmp_path / "q.json"
    out = tmp_path / "v.yaml"
    assert cli_main(["calibrate", str(log), "--config", str(DEMO_CFG), "-o", str(out), "--report", str(report)]) == 0
    r = json.loads(report.read_text())
    want = _plant_taus_as_measured()
    got = {int(g["gear"]): g["tau"] for g in r["gears"]}
    got[-1] = r["reverse"]["tau"]
    for loc, tau in want.items():
        assert abs(abs(got[loc]) / tau - 1) < 0.005, (loc, got[loc], tau)
    assert load_vehicle(out).n_forward == 5


def test_gear_never_driven_is_unknown(tmp_path: Path, capsys) -> None:
    log = tmp_path / "launch.log"
    assert cli_main(["sim", "--maneuver", "paper-launch", "--record", str(log), "--dry-run"]) == 0  # 1st..3rd
    report = tmp_path / "r.json"
    rc = cli_main(["calibrate", str(log), "--config", str(DEMO_CFG), "--report", str(report)])
    assert rc == 3
    r = json.loads(report.read_text())
    status = {g["gear"]: g["status"] for g in r["gears"]}
    # 1st is only held for ~0.5 s after the launch: too short to count as a steady segment
    assert (status["2"], status["3"], status["4"], status["5"]) == ("ok", "ok", "unknown", "unknown")
    assert r["reverse"]["status"] == "unknown"
    assert "4, 5" in capsys.readouterr().out


# --- the numeric core on synthetic data ------------------------------------------------------------------------------


def _synthetic(taus: list[float], seconds_each: float = 3.0, period_s: float = 0.012, seed: int = 0):
    """Steady driving in each gear (ratio noise 0.3 %), separated by 0.6 s of clutch-pressed shifts."""
    rng = np.random.default_rng(seed)
    t, we, ww, cl = [], [], [], []
    t0 = 0.0
    for tau in taus:
        n = int(seconds_each / period_s)
        e = np.linspace(200, 300, n)
        t.append(t0 + period_s * np.arange(n))
        we.append(e)
        ww.append(e * tau * (1 + 0.003 * rng.standard_normal(n)))
        cl.append(np.zeros(n))
        t0 += n * period_s
        m = int(0.6 / period_s)
        t.append(t0 + period_s * np.arange(m))
        we.append(np.full(m, 150.0))
        ww.append(np.full(m, 300 * tau))
        cl.append(np.ones(m))
        t0 += m * period_s
    return (np.concatenate(x) for x in (t, we, ww, cl))


def test_clusters_give_the_ratios_and_the_count() -> None:
    taus = [0.07, 0.12, 0.18, 0.24, 0.30]
    t, we, ww, cl = _synthetic(taus)
    r = calibrate(t, we, ww, period_s=0.012, clutch_pressed=cl)
    assert r.n_forward == 5 and r.unknown == ()
    for g, tau in zip(r.gears, taus, strict=True):
        assert abs(g.tau / tau - 1) < 0.002


@pytest.mark.parametrize("missing", [2, 3])
def test_missing_middle_gear_is_placed_and_unknown(missing: int) -> None:
    taus = [0.07, 0.12, 0.18, 0.24, 0.30]
    shown = [x for i, x in enumerate(taus) if i + 1 != missing]
    t, we, ww, cl = _synthetic(shown)
    r = calibrate(t, we, ww, period_s=0.012, clutch_pressed=cl, expected_gears=5, prior=Prior(taus=tuple(taus)))
    assert r.unknown == (missing,)
    assert r.gears[missing - 1].status == "unknown" and r.gears[missing - 1].tau == taus[missing - 1]
    for g in r.gears:
        if g.location != missing:
            assert abs(g.tau / taus[g.location - 1] - 1) < 0.002


def test_short_segment_is_rejected_not_guessed() -> None:
    t, we, ww, cl = _synthetic([0.07, 0.12])
    t2, we2, ww2, cl2 = _synthetic([0.18], seconds_each=0.7)
    r = calibrate(
        np.concatenate([t, t2 + t[-1] + 0.012]),
        np.concatenate([we, we2]),
        np.concatenate([ww, ww2]),
        period_s=0.012,
        clutch_pressed=np.concatenate([cl, cl2]),
        expected_gears=3,
    )
    assert r.unknown == (3,) and r.gears[2].tau is None
    assert any("not used" in n for n in r.notes)


def test_reverse_from_the_direction_signal() -> None:
    t, we, ww, cl = _synthetic([0.07, 0.12])
    n = t.size
    rev = np.zeros(n)
    tr = np.arange(n) * 0.012 + t[-1] + 0.012
    rev_ww = -np.linspace(200, 260, n) * 0.075
    r = calibrate(
        np.concatenate([t, tr]),
        np.concatenate([we, np.linspace(200, 260, n)]),
        np.concatenate([ww, rev_ww]),
        period_s=0.012,
        clutch_pressed=np.concatenate([cl, np.zeros(n)]),
        reverse=np.concatenate([rev, np.ones(n)]),
    )
    assert r.n_forward == 2
    assert r.reverse is not None and r.reverse.status == "ok"
    assert abs(r.reverse.tau / -0.075 - 1) < 0.002
