"""The bench runner: simulated CAN frames -> observer inputs on the 12 ms tick grid -> every method -> metrics.

The conversion is the live service's (sample-and-hold with ``gearcan.core.hold`` at each tick, the latest frame at
or before it): crank speed ``omega_e = rpm * 2 pi / 60``; wheel speed ``omega_w = v / r`` with v the mean of the
driven (front) wheels in m/s (a wheel flagged faulty is left out) and r the *observer's* tire radius, negative when
the ABS reports reverse travel and the vehicle model has a signed reverse; the ECU torque estimate where its valid
bit is set (NaN elsewhere); the clutch switch (0/1). A value older than ``stale_s`` is NaN. Frame timestamps carry
the ECUs' own phases, jitter and losses, so the inputs are as asynchronous as on the bus.

Each SimRun is simulated once and fed to every method's batch ``run``; the metrics are aggregated per method, per
maneuver and overall (``gearcan.bench.metrics``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gearcan.core.hold import hold, tick_grid
from gearcan.core.psi import reverse_psi_batch
from gearcan.core.types import BatchEstimate, Inputs
from gearcan.core.vehicle import Vehicle

from . import metrics as M

PERIOD_S = 0.012
"""The observer's sampling period (the paper's 12 ms)."""
STALE_S = 0.100
"""A held input older than this is treated as missing (NaN)."""
FRONT = (0, 1)
"""Columns of the driven wheels in ``AbsFrames.wheel_kmh`` (FL FR RL RR; the plant is front-wheel drive)."""
RPM_TO_RAD_S = 2.0 * math.pi / 60.0

ROBUSTNESS: dict[str, dict[str, Any]] = {
    "no-torque": {"torque_signal": False},
    "kb-0.7": {"kb_scale": (0.7, 0.7)},
    "kb-1.3": {"kb_scale": (1.3, 1.3)},
    "torque-x0.7": {"torque_scale": 0.7},
    "torque-x1.3": {"torque_scale": 1.3},
    "no-wheel-FL": {"missing_wheel": "FL"},
    "delay-2-frames": {"input_delay_frames": 2},
}
"""Robustness variants: plant overrides applied to every run of the suite (``gearcan.sim.simulate``): no torque
signal on CAN; the driveline's k and b scaled; the ECU's torque estimate scaled (a torque signal of unknown scale);
the front-left wheel-speed sensor faulted (one driven wheel left); the engine and ABS frames carrying values two
frames old (input delays)."""


def inputs_from_run(run: Any, vehicle: Vehicle, period_s: float = PERIOD_S, stale_s: float = STALE_S) -> Inputs:
    """Observer ``Inputs`` on the tick grid t_k = k * period_s over the run, as the live service would hold them."""
    ticks = tick_grid(0.0, float(run.duration_s), period_s)
    eng, abs_ = run.engine, run.abs

    def held(t: Any, values: Any) -> np.ndarray:
        v, age = hold(np.asarray(t, dtype=np.float64), np.asarray(values, dtype=np.float64), ticks)
        return np.where(age <= stale_s, v, np.nan)

    omega_e = held(eng.t_s, np.asarray(eng.rpm, dtype=np.float64) * RPM_TO_RAD_S)
    torque = np.where(np.asarray(eng.torque_valid, dtype=bool), np.asarray(eng.torque_Nm, dtype=np.float64), np.nan)
    T_e = held(eng.t_s, torque)
    clutch = held(eng.t_s, np.asarray(eng.clutch_pressed, dtype=np.float64))

    wheels = np.asarray(abs_.wheel_kmh, dtype=np.float64)[:, FRONT]
    fault = getattr(abs_, "wheel_fault", None)
    if fault is not None:
        wheels = np.where(np.asarray(fault, dtype=bool)[:, FRONT], np.nan, wheels)
    ok = np.isfinite(wheels)
    n_ok = ok.sum(axis=1)
    v_kmh = np.where(n_ok > 0, np.where(ok, wheels, 0.0).sum(axis=1) / np.maximum(n_ok, 1), np.nan)
    direction = np.asarray(getattr(abs_, "direction", np.zeros(v_kmh.shape[0])), dtype=np.float64)
    if vehicle.signed_reverse:
        v_kmh = np.where(direction < 0, -v_kmh, v_kmh)
    omega_w = held(abs_.t_s, v_kmh / 3.6 / vehicle.tire_radius_m)
    reverse = held(abs_.t_s, reverse_psi_batch(direction))
    return Inputs(
        t_s=ticks,
        omega_e_rad_s=omega_e,
        omega_w_rad_s=omega_w,
        T_e_Nm=T_e,
        clutch_pressed=clutch,
        reverse=reverse,
    )


def score(run: Any, est: BatchEstimate) -> M.RunMetrics:
    """Metrics' raw material of one method's output on one run."""
    tr = run.truth
    return M.score_run(
        tr.t_s,
        tr.location,
        tr.lever,
        est.t_s,
        est.location,
        est.valid,
        est.confidence,
        getattr(tr, "omega_e_rad_s", None),  # the true crank speed marks stalled engagements
    )


def maneuver_family(run: Any) -> str:
    """The named maneuver a run belongs to; the seeded random drives (``random-NNN``) form one group, ``random``."""
    meta = getattr(run, "meta", None) or {}
    for key in ("base_maneuver", "base", "family"):
        if isinstance(meta.get(key), str):
            return str(meta[key])
    name = str(run.maneuver)
    if name.startswith("random-"):
        return "random"
    for sep in ("#", "@", "/"):
        name = name.split(sep)[0]
    return name


@dataclass
class RunRecord:
    """One simulated run and each method's metrics on it (estimates kept only when asked, for plots)."""

    maneuver: str
    family: str
    seed: int
    duration_s: float
    metrics: dict[str, M.RunMetrics]
    estimates: dict[str, BatchEstimate] = field(default_factory=dict)
    run: Any = None
    inputs: Inputs | None = None


@dataclass
class VariantResult:
    """All runs of one suite under one set of plant overrides."""

    label: str
    overrides: dict[str, Any]
    records: list[RunRecord]
    sim_s: float = 0.0
    method_s: dict[str, float] = field(default_factory=dict)

    def summary(self, method: str, family: str | None = None, calibration: bool = False) -> dict[str, Any]:
        runs = [r.metrics[method] for r in self.records if family is None or r.family == family]
        return M.summarize(runs, calibration=calibration)

    @property
    def families(self) -> list[str]:
        seen: dict[str, None] = {}
        for r in self.records:
            seen.setdefault(r.family, None)
        return list(seen)


EstimatorFactory = Callable[[str], Any]
Simulate = Callable[..., Any]


def run_variant(
    specs: Sequence[Any],
    seed: int,
    methods: Sequence[str],
    make: EstimatorFactory,
    simulate: Simulate,
    vehicle: Vehicle,
    overrides: Mapping[str, Any] | None = None,
    label: str = "nominal",
    keep: Callable[[Any], bool] | None = None,
    progress: Callable[[str], None] | None = None,
    period_s: float = PERIOD_S,
) -> VariantResult:
    """Simulate every spec once (with ``overrides``), run every method on it, score; ``keep(run)`` keeps the
    estimates and inputs of the runs it selects (for plots)."""
    overrides = dict(overrides or {})
    estimators = {m: make(m) for m in methods}
    result = VariantResult(label, overrides, [], method_s={m: 0.0 for m in methods})
    for spec in specs:
        t0 = time.perf_counter()
        run = simulate(spec, seed=seed, **overrides)
        inputs = inputs_from_run(run, vehicle, period_s)
        result.sim_s += time.perf_counter() - t0
        rec = RunRecord(
            str(run.maneuver), maneuver_family(run), int(getattr(run, "seed", seed)), float(run.duration_s), {}
        )
        kept = keep is not None and keep(run)
        for m, est in estimators.items():
            t1 = time.perf_counter()
            est.reset()
            out = est.run(inputs)
            result.method_s[m] += time.perf_counter() - t1
            rec.metrics[m] = score(run, out)
            if kept:
                rec.estimates[m] = out
        if kept:
            rec.run, rec.inputs = run, inputs
        result.records.append(rec)
        if progress is not None:
            progress(f"{label}: {rec.maneuver} ({rec.duration_s:.0f} s)")
    return result


def bench_report(
    suite: str,
    seed: int,
    methods: Sequence[str],
    variants: Iterable[VariantResult],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The JSON document: suite, seed, engagements, methods (overall, with calibration), per_maneuver and
    robustness (one entry per non-nominal variant)."""
    variants = list(variants)
    nominal = variants[0]
    any_method = methods[0] if methods else None
    n_eng = nominal.summary(any_method)["engagements"] if any_method else 0
    doc: dict[str, Any] = {
        "suite": suite,
        "seed": seed,
        "engagements": n_eng,
        "runs": len(nominal.records),
        "duration_s": round(sum(r.duration_s for r in nominal.records), 1),
        "methods": {m: nominal.summary(m, calibration=True) for m in methods},
        "per_maneuver": {
            fam: {
                "runs": sum(1 for r in nominal.records if r.family == fam),
                "methods": {m: nominal.summary(m, family=fam) for m in methods},
            }
            for fam in nominal.families
        },
        "robustness": {
            v.label: {"overrides": _jsonable(v.overrides), "methods": {m: v.summary(m) for m in methods}}
            for v in variants[1:]
        },
        "timing_s": {
            v.label: {"sim": round(v.sim_s, 2), **{m: round(s, 2) for m, s in v.method_s.items()}} for v in variants
        },
    }
    if extra:
        doc.update(extra)
    return doc


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
