"""Calibration results as a vehicle YAML (the schema of ``gearcan.config.vehicle``), a JSON report and a text table."""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path
from typing import Any

import yaml

from gearcan.config.vehicle import vehicle_to_mapping
from gearcan.core.types import R, location_name
from gearcan.core.vehicle import GearParams, Vehicle
from gearcan.errors import GearcanError

from .calibrate import CalibrationResult, GearFit, Prior

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def prior_from_vehicle(vehicle: Vehicle) -> Prior:
    """The calibration prior (ratios, k_i, b_i, inertias) of a vehicle file."""
    fwd = [g for g in vehicle.gears if g.location != R]
    rev = [g for g in vehicle.gears if g.location == R]
    return Prior(
        taus=tuple(g.tau for g in fwd),
        tau_reverse=rev[0].tau if rev else None,
        k_Nm_rad=tuple(g.k_Nm_rad for g in fwd),
        b_Nms_rad=tuple(g.b_Nms_rad for g in fwd),
        k_reverse=rev[0].k_Nm_rad if rev else None,
        b_reverse=rev[0].b_Nms_rad if rev else None,
        j_e_kgm2=vehicle.j_e_kgm2,
        j_w_kgm2=vehicle.j_w_kgm2,
        b_e_Nms_rad=vehicle.b_e_Nms_rad,
        tire_radius_m=vehicle.tire_radius_m,
    )


def _k_b_default(prior: Vehicle, tau: float) -> tuple[float, float]:
    """k, b for a gear the prior does not have: the prior's nearest gear scaled by (tau/tau_near)^2 (shaft at the
    wheel referred to the crank)."""
    near = min(prior.gears, key=lambda g: abs(math.log(abs(g.tau) / abs(tau))))
    f = (tau / near.tau) ** 2
    return near.k_Nm_rad * f, near.b_Nms_rad * f


def result_to_vehicle(result: CalibrationResult, prior: Vehicle, name: str | None = None) -> Vehicle:
    """A Vehicle with the calibrated ratios (and k_i/b_i where fitted); the rest from ``prior``.

    Raises GearcanError when a gear's ratio is unknown and the prior has none to keep (the file would be a guess).
    """
    if not result.gears:
        raise GearcanError(
            "cannot write a vehicle file: no steady driving in any gear (clutch released, engine above 700 rpm, "
            "wheels above 4.5 rad/s)"
        )
    missing = [g.location for g in result.gears if g.tau is None]
    if missing:
        raise GearcanError(
            "cannot write a vehicle file: no ratio for gear(s) "
            + ", ".join(map(str, missing))
            + " (no steady segment in the log and none in the prior vehicle); drive those gears or give --gears"
        )
    gears: list[GearParams] = []
    fits: list[GearFit] = list(result.gears)
    if result.reverse is not None and result.reverse.tau is not None:
        fits.append(result.reverse)
    elif prior.has_reverse:
        pr = prior.gear(R)
        fits.append(GearFit(location=R, status="prior", tau=pr.tau, k_Nm_rad=pr.k_Nm_rad, b_Nms_rad=pr.b_Nms_rad))
    for f in fits:
        assert f.tau is not None
        k, b = f.k_Nm_rad, f.b_Nms_rad
        if k is None or b is None:
            k, b = _k_b_default(prior, f.tau)
        gears.append(GearParams(location=f.location, tau=float(f.tau), k_Nm_rad=float(k), b_Nms_rad=float(b)))
    sources = dict(prior.sources)
    sources["calibration"] = f"gearcan calibrate, {_dt.date.today().isoformat()}"
    for f in fits:
        key = f"gear {location_name(f.location)}"
        if f.status == "ok":
            txt = f"tau from {f.support_s:.1f} s of steady data in {f.segments} segment(s), spread {f.spread_rel:.2%}"
        elif f.status == "prior":
            txt = "not in the log: kept from the prior vehicle"
        else:
            txt = f"UNKNOWN: {f.note}"
        txt += "; k, b " + ("fitted on clutch engagements" if f.kb_status == "fitted" else "defaults (not fitted)")
        sources[key] = txt
    return Vehicle(
        name=name or prior.name,
        j_e_kgm2=prior.j_e_kgm2,
        j_w_kgm2=prior.j_w_kgm2,
        b_e_Nms_rad=prior.b_e_Nms_rad,
        b_w_Nms_rad=prior.b_w_Nms_rad,
        tire_radius_m=prior.tire_radius_m,
        gears=tuple(gears),
        mu_s=prior.mu_s,
        mu_d=prior.mu_d,
        sources=sources,
    )


def vehicle_yaml(vehicle: Vehicle, result: CalibrationResult, log: str, rpm_per_kmh: bool = True) -> str:
    """The vehicle file text: a comment header with the fit quality, then the explicit taus/k/b mapping."""
    lines = [
        f"# {vehicle.name}: written by `gearcan calibrate` from {log}",
        "# tau = omega_w / omega_e (wheel over crank speed); k, b per gear referred to the crank (R last).",
        f"# {result.steady_s:.1f} s of steady driving in {result.duration_s:.1f} s of log.",
    ]
    kmh_per_rad_s = 3.6 * vehicle.tire_radius_m
    for f in [*result.gears, *([result.reverse] if result.reverse else [])]:
        name = location_name(f.location)
        if f.tau is None:
            lines.append(f"#   gear {name}: UNKNOWN ({f.note})")
            continue
        extra = f" = {1.0 / abs(f.tau) * RPM_PER_RAD_S / kmh_per_rad_s:.2f} rpm per km/h" if rpm_per_kmh else ""
        state = "ok" if f.status == "ok" else f.status.upper()
        lines.append(
            f"#   gear {name}: tau {abs(f.tau):.5f}{extra} [{state}]"
            + (f", spread {f.spread_rel:.2%}, {f.support_s:.1f} s" if f.status == "ok" else f" ({f.note})")
        )
    t = result.torque
    lines.append(f"# engine torque signal: {t.status}" + (f" ({t.note})" if t.note else ""))
    mapping = _rounded(vehicle_to_mapping(vehicle))
    sources = mapping.pop("sources", None)
    body = yaml.safe_dump(mapping, sort_keys=False, default_flow_style=None, width=118)
    if sources:
        body += yaml.safe_dump({"sources": sources}, sort_keys=False, default_flow_style=False, width=118)
    return "\n".join(lines) + "\n" + body


def _rounded(x: Any) -> Any:
    """Floats to 6 significant digits (a vehicle file is read by people)."""
    if isinstance(x, float):
        return float(f"{x:.6g}")
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_rounded(v) for v in x]
    return x


def _f(x: float | None, nd: int = 6) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


def report_dict(result: CalibrationResult, tire_radius_m: float) -> dict[str, Any]:
    """JSON-friendly report of a calibration."""

    def gear(f: GearFit) -> dict[str, Any]:
        rpk = None
        if f.tau is not None:
            rpk = _f(1.0 / abs(f.tau) * RPM_PER_RAD_S / (3.6 * tire_radius_m), 3)
        return {
            "gear": location_name(f.location),
            "status": f.status,
            "tau": _f(f.tau),
            "rpm_per_kmh": rpk,
            "spread_rel": _f(f.spread_rel, 5),
            "support_s": _f(f.support_s, 3),
            "segments": f.segments,
            "k_Nm_rad": _f(f.k_Nm_rad, 3),
            "b_Nms_rad": _f(f.b_Nms_rad, 4),
            "kb_status": f.kb_status,
            "kb_r2": _f(f.kb_r2, 3),
            "kb_engagements": f.kb_engagements,
            "note": f.note,
        }

    t = result.torque
    return {
        "forward_gears": result.n_forward,
        "unknown": [location_name(x) for x in result.unknown],
        "gears": [gear(f) for f in result.gears],
        "reverse": gear(result.reverse) if result.reverse else None,
        "torque": {
            "status": t.status,
            "scale": _f(t.scale, 6),
            "offset_Nm": _f(t.offset_Nm, 3),
            "r2": _f(t.r2, 3),
            "per_gear_scale": {str(k): _f(v, 6) for k, v in t.per_gear_scale.items()},
            "note": t.note,
        },
        "clusters_rejected": [{"tau": _f(c.tau), "support_s": _f(c.support_s, 3)} for c in result.rejected],
        "steady_s": _f(result.steady_s, 3),
        "duration_s": _f(result.duration_s, 3),
        "notes": list(result.notes),
    }


def report_text(result: CalibrationResult, tire_radius_m: float) -> str:
    """Human-readable table of a calibration."""
    d = report_dict(result, tire_radius_m)
    out = [
        f"forward gears: {d['forward_gears']}"
        + (f"   UNKNOWN: {', '.join(d['unknown'])}" if d["unknown"] else "   (all found in the log)"),
        f"{'gear':>4} {'status':>8} {'tau':>9} {'rpm/kmh':>8} {'spread':>7} {'steady s':>8} {'k Nm/rad':>9} "
        f"{'b Nms/rad':>9} {'k,b':>8}",
    ]
    rows = [*d["gears"], *([d["reverse"]] if d["reverse"] else [])]
    for g in rows:

        def fmt(v: Any, spec: str) -> str:
            return format(v, spec) if v is not None else "-"

        spread = f"{g['spread_rel']:.2%}" if g["spread_rel"] is not None else "-"
        out.append(
            f"{g['gear']:>4} {g['status']:>8} {fmt(g['tau'], '9.5f')} {fmt(g['rpm_per_kmh'], '8.2f')} {spread:>7} "
            f"{fmt(g['support_s'], '8.2f')} {fmt(g['k_Nm_rad'], '9.1f')} {fmt(g['b_Nms_rad'], '9.3f')} "
            f"{g['kb_status']:>8}"
        )
    t = d["torque"]
    line = f"engine torque: {t['status']}"
    if t["scale"] is not None and t["status"] != "given":
        line += f" (scale {t['scale']:.5g} Nm/count, offset {t['offset_Nm']:.1f} Nm, R^2 {t['r2']})"
    if t["note"]:
        line += f": {t['note']}"
    out.append(line)
    for g in rows:
        if g["note"]:
            out.append(f"note: gear {g['gear']}: {g['note']}")
    out.extend(f"note: {n}" for n in d["notes"])
    return "\n".join(out)


def write_text(path: str | Path, text: str) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
