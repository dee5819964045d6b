"""Offline calibration of a car's driveline from a logged drive (pure numpy on arrays on the tick grid).

What it finds, and how:

- forward gear ratios tau_i = omega_w / omega_e: the log-ratio ln(omega_w/omega_e) is sampled where the driveline is
  *steady* (clutch released when the switch is mapped, engine and wheels above a minimum speed, and the log-ratio
  inside a band of ``max_window_spread`` over a window of ``window_s``); a kernel density of those samples has one
  peak per engaged gear; each cluster (the samples between two density valleys) gives tau_i as its median;
- reverse: the same on the samples where the reverse light / wheel direction says "reverse" (tau_R < 0 when the
  wheel speed is signed);
- the engine torque signal's scale and offset, when it is uncalibrated, from the rigid-driveline dynamics
  ``(j_e + j_w tau_i^2) d(omega_e)/dt = T_e - tau_i r F_road`` with ``T_e = s (raw - z)``: a linear least-squares fit
  of raw on (1, J_i d(omega_e)/dt, tau_i r); accepted only when it is consistent across gears, else "unknown";
- k_i, b_i (referred to the crank): on each clutch engagement, the shaft torque
  ``T_s = T_e - b_e omega_e - j_e d(omega_e)/dt`` against the torsion angle ``alpha = int(omega_e - omega_w/tau_i)``:
  least squares ``T_s = k_i alpha + b_i d(alpha)/dt + c``; kept only when the fit explains the data.

Nothing here guesses: a gear without a steady segment has status ``unknown``, a torque fit that does not hold has
status ``unknown``, a k_i/b_i fit that does not explain the data keeps the prior values with status ``default``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter1d, minimum_filter1d
from scipy.signal import savgol_filter

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


@dataclass(frozen=True)
class CalibrationSettings:
    """Thresholds of the steady-segment detector and the clustering (defaults suit passenger cars)."""

    min_engine_rad_s: float = 700.0 / RPM_PER_RAD_S
    """Engine speed below which the ratio is not used (idle, stalling)."""
    min_wheel_rad_s: float = 4.5
    """Wheel speed below which the ratio is not used (about 5 km/h with r = 0.31 m; wheel sensors are coarse)."""
    window_s: float = 0.4
    """Width of the centred window in which the ratio must stay inside ``max_window_spread``."""
    max_window_spread: float = 0.06
    """Largest range of ln(omega_w/omega_e) in a window that still counts as one locked gear (adjacent gears of a
    manual box differ by 0.15..0.55 in ln)."""
    clutch_margin_s: float = 0.1
    """Samples this close to a pressed clutch are not steady."""
    bandwidth: float = 0.008
    """Kernel width (in ln ratio) of the density whose peaks are the gears."""
    min_support_s: float = 0.5
    """A cluster needs at least this much steady time to count as a gear."""
    min_gear_gap: float = 0.07
    """Peaks closer than this (in ln ratio) are one gear."""
    engagement_window_s: float = 1.5
    """Length of the transient after a clutch engagement used for the k_i, b_i fit."""
    min_fit_r2: float = 0.6
    """Smallest coefficient of determination for accepting a k_i/b_i or torque fit."""


@dataclass(frozen=True)
class RatioCluster:
    """One peak of the steady-ratio density: ratio tau (median), robust relative spread, support and segments."""

    tau: float
    spread_rel: float
    support_s: float
    segments: int

    @property
    def overall_ratio(self) -> float:
        """omega_e / omega_w, the crank-to-wheel reduction (gearbox x final drive)."""
        return 1.0 / self.tau


@dataclass(frozen=True)
class GearFit:
    """Calibration of one gear location. ``status``: ``ok`` (from the log) or ``unknown`` (no steady segment)."""

    location: int
    status: str
    tau: float | None
    spread_rel: float = float("nan")
    support_s: float = 0.0
    segments: int = 0
    k_Nm_rad: float | None = None
    b_Nms_rad: float | None = None
    kb_status: str = "default"
    kb_r2: float = float("nan")
    kb_engagements: int = 0
    note: str = ""


@dataclass(frozen=True)
class TorqueFit:
    """Engine torque signal calibration ``T_e = scale * raw + offset`` [Nm]; ``status`` ``ok``, ``given`` or
    ``unknown``."""

    status: str
    scale: float | None = None
    offset_Nm: float | None = None
    r2: float = float("nan")
    per_gear_scale: dict[int, float] = field(default_factory=dict)
    note: str = ""


@dataclass(frozen=True)
class CalibrationResult:
    """Everything ``calibrate`` found, in the vehicle's location order (1..n, then R when known)."""

    gears: tuple[GearFit, ...]
    reverse: GearFit | None
    torque: TorqueFit
    clusters: tuple[RatioCluster, ...]
    rejected: tuple[RatioCluster, ...]
    steady_s: float
    duration_s: float
    notes: tuple[str, ...]

    @property
    def n_forward(self) -> int:
        return len(self.gears)

    @property
    def unknown(self) -> tuple[int, ...]:
        """Locations that the log could not calibrate."""
        locs = [g.location for g in self.gears if g.status != "ok"]
        if self.reverse is not None and self.reverse.status != "ok":
            locs.append(self.reverse.location)
        return tuple(locs)


# --------------------------------------------------------------------------------------------------------------------
# steady segments and clustering


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """Contiguous True runs of ``mask`` as (start, stop) index pairs."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[0::2].tolist(), d[1::2].tolist(), strict=True))


def usable_mask(
    omega_e_rad_s: FloatArray,
    omega_w_rad_s: FloatArray,
    clutch_pressed: FloatArray | None,
    period_s: float,
    settings: CalibrationSettings,
) -> BoolArray:
    """Samples where the ratio means something: both speeds finite and above their minimum, clutch not pressed
    (nor pressed within ``clutch_margin_s``; NaN clutch counts as released)."""
    we = np.asarray(omega_e_rad_s, dtype=np.float64)
    ww = np.abs(np.asarray(omega_w_rad_s, dtype=np.float64))
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(we) & np.isfinite(ww) & (we > settings.min_engine_rad_s) & (ww > settings.min_wheel_rad_s)
    if clutch_pressed is not None:
        with np.errstate(invalid="ignore"):
            pressed = np.asarray(clutch_pressed, dtype=np.float64) > 0.5
        margin = max(1, int(round(settings.clutch_margin_s / period_s)) * 2 + 1)
        pressed = maximum_filter1d(pressed.astype(np.uint8), margin, mode="nearest").astype(bool)
        ok &= ~pressed
    return ok


def steady_mask(log_ratio: FloatArray, usable: BoolArray, period_s: float, settings: CalibrationSettings) -> BoolArray:
    """Samples whose centred window of ``window_s`` is all usable with a log-ratio range <= ``max_window_spread``."""
    n = log_ratio.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    w = max(3, int(round(settings.window_s / period_s)) | 1)
    lr = np.where(usable, log_ratio, np.nan)
    hi = maximum_filter1d(np.where(usable, lr, -np.inf), w, mode="nearest")
    lo = minimum_filter1d(np.where(usable, lr, np.inf), w, mode="nearest")
    all_ok = minimum_filter1d(usable.astype(np.uint8), w, mode="nearest").astype(bool)
    with np.errstate(invalid="ignore"):
        return all_ok & ((hi - lo) <= settings.max_window_spread)


def cluster_log_ratios(
    log_ratio: FloatArray, steady: BoolArray, period_s: float, settings: CalibrationSettings
) -> tuple[list[RatioCluster], list[RatioCluster], NDArray[np.int64]]:
    """Peaks of the kernel density of the steady log-ratios; returns (accepted clusters sorted by tau, rejected
    clusters, the cluster index of each sample (-1 when not steady or rejected))."""
    label = np.full(log_ratio.shape[0], -1, dtype=np.int64)
    x = log_ratio[steady]
    if x.size == 0:
        return [], [], label
    bw = settings.bandwidth
    step = bw / 4.0
    grid = np.arange(x.min() - 4 * bw, x.max() + 4 * bw + step, step)
    # histogram then Gaussian smoothing: O(n + grid) instead of O(n * grid)
    hist, edges = np.histogram(x, bins=np.append(grid - step / 2, grid[-1] + step / 2))
    kx = np.arange(-4 * bw, 4 * bw + step / 2, step)
    kern = np.exp(-0.5 * (kx / bw) ** 2)
    dens = np.convolve(hist.astype(np.float64), kern, mode="same")
    # valleys split the axis; a peak's cluster is the samples between the valleys around it
    peaks = np.flatnonzero((dens[1:-1] > dens[:-2]) & (dens[1:-1] >= dens[2:])) + 1
    if peaks.size == 0:
        peaks = np.array([int(np.argmax(dens))])
    # merge peaks closer than min_gear_gap (keep the higher one)
    merged: list[int] = []
    for p in peaks.tolist():
        if merged and grid[p] - grid[merged[-1]] < settings.min_gear_gap:
            if dens[p] > dens[merged[-1]]:
                merged[-1] = p
            continue
        merged.append(p)
    bounds = [-np.inf]
    for a, b in itertools.pairwise(merged):
        bounds.append(float(grid[a + int(np.argmin(dens[a : b + 1]))]))
    bounds.append(np.inf)
    steady_idx = np.flatnonzero(steady)
    which = np.searchsorted(np.array(bounds[1:-1]), x, side="right")
    accepted: list[RatioCluster] = []
    rejected: list[RatioCluster] = []
    for c in range(len(merged)):
        sel = which == c
        if not np.any(sel):
            continue
        xs = x[sel]
        med = float(np.median(xs))
        q75, q25 = np.percentile(xs, [75, 25])
        support = float(sel.sum() * period_s)
        member = np.zeros_like(steady)
        member[steady_idx[sel]] = True
        segments = sum(1 for a, b in _runs(member) if (b - a) * period_s >= settings.window_s / 2)
        cl = RatioCluster(
            tau=math.exp(med), spread_rel=float((q75 - q25) / 1.349), support_s=support, segments=segments
        )
        if support >= settings.min_support_s:
            label[steady_idx[sel]] = len(accepted)
            accepted.append(cl)
        else:
            rejected.append(cl)
    return accepted, rejected, label


def _assign_to_slots(taus: list[float], n_slots: int, prior: list[float] | None) -> tuple[list[int], str]:
    """Gear numbers (0-based slots) for clusters sorted by tau: nearest prior ratio when a prior is given, else the
    assignment whose ln(tau) is the smoothest (quadratic) function of the gear number."""
    k = len(taus)
    if prior is not None and len(prior) == n_slots:
        lp = np.log(np.asarray(prior))
        best: tuple[float, tuple[int, ...]] | None = None
        for combo in itertools.combinations(range(n_slots), k):
            cost = float(np.sum((np.log(taus) - lp[list(combo)]) ** 2))
            if best is None or cost < best[0]:
                best = (cost, combo)
        assert best is not None
        return list(best[1]), "matched to the prior ratios"
    if k == n_slots:
        return list(range(k)), "in order"
    if k < 3:
        return list(range(k)), "too few gears to place the gaps: assumed gears 1..k"
    lt = np.log(np.asarray(taus))
    scored: list[tuple[float, tuple[int, ...]]] = []
    for combo in itertools.combinations(range(n_slots), k):
        idx = np.asarray(combo, dtype=np.float64)
        deg = 2 if k >= 4 else 1
        coef = np.polyfit(idx, lt, deg)
        scored.append((float(np.sum((np.polyval(coef, idx) - lt) ** 2)), combo))
    scored.sort()
    note = "placed by the smoothest ratio progression"
    if len(scored) > 1 and scored[1][0] < 2.0 * scored[0][0] + 1e-6:
        note += " (ambiguous: give a prior vehicle to be sure)"
    return list(scored[0][1]), note


# --------------------------------------------------------------------------------------------------------------------
# torque signal and driveline stiffness


def _derivative(x: FloatArray, period_s: float, window_s: float = 0.25) -> FloatArray:
    """Savitzky-Golay derivative (quadratic, ``window_s`` wide) of a NaN-free series."""
    w = max(5, int(round(window_s / period_s)) | 1)
    if x.shape[0] < w:
        return np.gradient(x, period_s) if x.shape[0] > 1 else np.zeros_like(x)
    return np.asarray(savgol_filter(x, w, 2, deriv=1, delta=period_s), dtype=np.float64)


def _lstsq_r2(X: FloatArray, y: FloatArray) -> tuple[FloatArray, float]:
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    ss = float(np.sum((y - y.mean()) ** 2))
    return coef, (1.0 - float(np.sum(res**2)) / ss) if ss > 0 else float("nan")


def fit_torque_signal(
    raw: FloatArray,
    omega_e_rad_s: FloatArray,
    gear_slot: NDArray[np.int64],
    taus: list[float],
    period_s: float,
    *,
    j_e_kgm2: float,
    j_w_kgm2: float,
    tire_radius_m: float,
    settings: CalibrationSettings,
) -> TorqueFit:
    """Scale and offset of an uncalibrated torque signal: raw = z + (1/s) J_i d(omega_e)/dt + c tau_i r on the
    steady in-gear samples (``gear_slot >= 0``); accepted when R^2 >= ``min_fit_r2`` and the per-gear scales agree
    within 25 %. The scale is only as good as the assumed inertias (j_w carries the vehicle mass)."""
    raw = np.asarray(raw, dtype=np.float64)
    sel = (gear_slot >= 0) & np.isfinite(raw)
    if sel.sum() < 50:
        return TorqueFit(status="unknown", note="not enough steady in-gear samples with a torque value")
    we = np.where(np.isfinite(omega_e_rad_s), omega_e_rad_s, 0.0)
    dwe = _derivative(we, period_s)
    tau = np.asarray(taus)[np.maximum(gear_slot, 0)]
    J = j_e_kgm2 + j_w_kgm2 * tau**2
    X = np.column_stack([np.ones(raw.shape[0]), J * dwe, tau * tire_radius_m])
    coef, r2 = _lstsq_r2(X[sel], raw[sel])
    per_gear: dict[int, float] = {}
    for slot in np.unique(gear_slot[sel]).tolist():
        s2 = sel & (gear_slot == slot)
        if s2.sum() < 50:
            continue
        c2, _ = _lstsq_r2(X[s2][:, :2], raw[s2])
        if c2[1] > 0:
            per_gear[int(slot) + 1] = float(1.0 / c2[1])
    if not coef[1] > 0:
        return TorqueFit(status="unknown", r2=r2, per_gear_scale=per_gear, note="the fitted scale is not positive")
    scale = float(1.0 / coef[1])
    offset = float(-coef[0] * scale)
    spread = (max(per_gear.values()) / min(per_gear.values()) - 1.0) if len(per_gear) >= 2 else float("inf")
    if not (r2 >= settings.min_fit_r2 and spread <= 0.25):
        return TorqueFit(
            status="unknown",
            scale=scale,
            offset_Nm=offset,
            r2=r2,
            per_gear_scale=per_gear,
            note=f"fit does not hold (R^2 {r2:.2f}, per-gear scales differ by {spread * 100:.0f} %): set the "
            "signal's scale and offset in the config by hand",
        )
    return TorqueFit(status="ok", scale=scale, offset_Nm=offset, r2=r2, per_gear_scale=per_gear, note="from dynamics")


def fit_shaft(
    t_s: FloatArray,
    omega_e_rad_s: FloatArray,
    omega_w_rad_s: FloatArray,
    T_e_Nm: FloatArray,
    segments: list[tuple[int, int]],
    tau: float,
    period_s: float,
    *,
    j_e_kgm2: float,
    b_e_Nms_rad: float,
) -> tuple[float, float, float, int]:
    """Least squares of T_s = k alpha + b d(alpha)/dt + c_j (one constant per engagement j) over the given index
    segments, with T_s = T_e - b_e omega_e - j_e d(omega_e)/dt and alpha = int(omega_e - omega_w / tau) dt.
    Returns (k, b, R^2, number of segments used)."""
    rows_x: list[FloatArray] = []
    rows_y: list[FloatArray] = []
    used = 0
    for j, (a, b) in enumerate(segments):
        we, ww, te = omega_e_rad_s[a:b], np.abs(omega_w_rad_s[a:b]), T_e_Nm[a:b]
        if b - a < 20 or not (np.all(np.isfinite(we)) and np.all(np.isfinite(ww)) and np.all(np.isfinite(te))):
            continue
        slip = _smooth(we - ww / abs(tau), period_s)
        alpha = np.cumsum(slip) * period_s
        ts = te - b_e_Nms_rad * we - j_e_kgm2 * _derivative(we, period_s)
        onehot = np.zeros((b - a, len(segments)))
        onehot[:, j] = 1.0
        rows_x.append(np.column_stack([alpha, slip, onehot]))
        rows_y.append(ts)
        used += 1
    if not used:
        return float("nan"), float("nan"), float("nan"), 0
    X = np.vstack(rows_x)
    keep = np.any(X[:, 2:] != 0, axis=0)
    X = np.column_stack([X[:, :2], X[:, 2:][:, keep]])
    coef, r2 = _lstsq_r2(X, np.concatenate(rows_y))
    return float(coef[0]), float(coef[1]), r2, used


def _smooth(x: FloatArray, period_s: float, window_s: float = 0.1) -> FloatArray:
    w = max(3, int(round(window_s / period_s)) | 1)
    if x.shape[0] < w:
        return x
    return np.asarray(savgol_filter(x, w, 2), dtype=np.float64)


# --------------------------------------------------------------------------------------------------------------------
# the whole calibration


@dataclass(frozen=True)
class Prior:
    """What is known before the log: ratios (tau, forward gears in order), reverse tau, inertias, k_i and b_i."""

    taus: tuple[float, ...] | None = None
    tau_reverse: float | None = None
    k_Nm_rad: tuple[float, ...] | None = None
    b_Nms_rad: tuple[float, ...] | None = None
    k_reverse: float | None = None
    b_reverse: float | None = None
    j_e_kgm2: float = 0.2
    j_w_kgm2: float = 150.0
    b_e_Nms_rad: float = 0.02
    tire_radius_m: float = 0.3


def calibrate(
    t_s: FloatArray,
    omega_e_rad_s: FloatArray,
    omega_w_rad_s: FloatArray,
    *,
    period_s: float,
    clutch_pressed: FloatArray | None = None,
    reverse: FloatArray | None = None,
    torque: FloatArray | None = None,
    torque_is_Nm: bool = True,
    expected_gears: int | None = None,
    prior: Prior | None = None,
    settings: CalibrationSettings | None = None,
) -> CalibrationResult:
    """Calibrate gear ratios, reverse, the torque signal and k_i/b_i from inputs on a uniform grid.

    ``torque`` is the engine torque in Nm (``torque_is_Nm``) or a raw uncalibrated signal whose scale/offset is fitted.
    ``expected_gears`` (or the prior's count) fixes the number of forward gears; the gears the log does not show are
    ``unknown``. Without either, the number of forward gears is the number of clusters found.
    """
    st = settings or CalibrationSettings()
    pr = prior or Prior()
    t_s = np.asarray(t_s, dtype=np.float64)
    we = np.asarray(omega_e_rad_s, dtype=np.float64)
    ww_signed = np.asarray(omega_w_rad_s, dtype=np.float64)
    ww = np.abs(ww_signed)
    n = t_s.shape[0]
    notes: list[str] = []
    duration = float(t_s[-1] - t_s[0]) if n else 0.0
    is_rev = np.zeros(n, dtype=bool)
    if reverse is not None:
        with np.errstate(invalid="ignore"):
            is_rev = np.asarray(reverse, dtype=np.float64) > 0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        log_ratio = np.log(ww / we)
    usable = usable_mask(we, ww, clutch_pressed, period_s, st)
    if clutch_pressed is None:
        notes.append("no clutch switch mapped: steady segments come from the ratio alone")
    steady_fwd = steady_mask(log_ratio, usable & ~is_rev, period_s, st)
    clusters, rejected, label = cluster_log_ratios(log_ratio, steady_fwd, period_s, st)
    for c in rejected:
        notes.append(
            f"ratio cluster at tau={c.tau:.4f} (overall {c.overall_ratio:.2f}) has only {c.support_s:.2f} s of steady "
            f"data (< {st.min_support_s} s): not used"
        )

    n_fwd = expected_gears or (len(pr.taus) if pr.taus else None) or len(clusters)
    if len(clusters) > n_fwd:
        notes.append(
            f"found {len(clusters)} ratio clusters but the car has {n_fwd} forward gears: kept the {n_fwd} "
            "with the most steady time"
        )
        order = sorted(range(len(clusters)), key=lambda i: -clusters[i].support_s)[:n_fwd]
        keep = sorted(order)
        remap = {old: new for new, old in enumerate(keep)}
        rejected = rejected + [c for i, c in enumerate(clusters) if i not in remap]
        clusters = [clusters[i] for i in keep]
        lut = np.full(len(remap) + len(rejected) + 2, -1, dtype=np.int64)
        for old, new in remap.items():
            lut[old] = new
        label = np.where(label >= 0, lut[np.maximum(label, 0)], -1)
    slots, how = _assign_to_slots([c.tau for c in clusters], n_fwd, list(pr.taus) if pr.taus else None)
    if len(clusters) < n_fwd:
        notes.append(f"{len(clusters)} of {n_fwd} forward gears found; clusters {how}")
    slot_of_cluster = dict(enumerate(slots))
    slot_lut = np.array([slot_of_cluster[i] for i in range(len(clusters))] + [-1], dtype=np.int64)
    gear_slot = np.where(label >= 0, slot_lut[np.where(label >= 0, label, len(clusters))], -1)
    taus_all = [float("nan")] * n_fwd
    for ci, slot in slot_of_cluster.items():
        taus_all[slot] = clusters[ci].tau
    if pr.taus:
        taus_for_fit = [taus_all[i] if math.isfinite(taus_all[i]) else pr.taus[i] for i in range(n_fwd)]
    else:
        taus_for_fit = taus_all

    # torque signal
    torque_Nm: FloatArray | None = None
    if torque is None:
        tfit = TorqueFit(status="unknown", note="no engine torque signal mapped")
    elif torque_is_Nm:
        tfit = TorqueFit(status="given", scale=1.0, offset_Nm=0.0, note="the config gives the torque in Nm")
        torque_Nm = np.asarray(torque, dtype=np.float64)
    else:
        tfit = fit_torque_signal(
            np.asarray(torque, dtype=np.float64),
            we,
            gear_slot,
            [x if math.isfinite(x) else 1.0 for x in taus_for_fit],
            period_s,
            j_e_kgm2=pr.j_e_kgm2,
            j_w_kgm2=pr.j_w_kgm2,
            tire_radius_m=pr.tire_radius_m,
            settings=st,
        )
        if tfit.status == "ok" and tfit.scale is not None and tfit.offset_Nm is not None:
            torque_Nm = tfit.scale * np.asarray(torque, dtype=np.float64) + tfit.offset_Nm

    # engagements: the first engagement_window_s of every steady run of one gear that starts after a clutch press
    engagements: dict[int, list[tuple[int, int]]] = {}
    win = int(round(st.engagement_window_s / period_s))
    for a, b in _runs(gear_slot >= 0):
        slot = int(gear_slot[a])
        pre = max(0, a - int(round(0.5 / period_s)))
        after_press = clutch_pressed is None or bool(np.nanmax(np.asarray(clutch_pressed)[pre : a + 1]) > 0.5)
        if after_press and b - a >= 20:
            engagements.setdefault(slot, []).append((a, min(b, a + win)))

    gears: list[GearFit] = []
    for slot in range(n_fwd):
        ci = next((c for c, s in slot_of_cluster.items() if s == slot), None)
        prior_k = pr.k_Nm_rad[slot] if pr.k_Nm_rad and slot < len(pr.k_Nm_rad) else None
        prior_b = pr.b_Nms_rad[slot] if pr.b_Nms_rad and slot < len(pr.b_Nms_rad) else None
        if ci is None:
            prior_tau = pr.taus[slot] if pr.taus else None
            gears.append(
                GearFit(
                    location=slot + 1,
                    status="unknown",
                    tau=prior_tau,
                    k_Nm_rad=prior_k,
                    b_Nms_rad=prior_b,
                    note="no steady segment in this gear"
                    + (": ratio kept from the prior vehicle" if prior_tau else ": ratio unknown"),
                )
            )
            continue
        c = clusters[ci]
        k, b, kb_status, r2, used = prior_k, prior_b, "default", float("nan"), 0
        note = ""
        if torque_Nm is None:
            note = "k, b: no calibrated torque, kept defaults"
        elif slot not in engagements:
            note = "k, b: no clutch engagement into this gear, kept defaults"
        else:
            kf, bf, r2, used = fit_shaft(
                t_s, we, ww_signed, torque_Nm, engagements[slot], c.tau, period_s,
                j_e_kgm2=pr.j_e_kgm2, b_e_Nms_rad=pr.b_e_Nms_rad,
            )  # fmt: skip
            if used and r2 >= st.min_fit_r2 and kf > 0 and bf >= 0:
                k, b, kb_status = kf, bf, "fitted"
            elif used and r2 >= st.min_fit_r2:
                note = f"k, b: least squares gives k={kf:.3g}, b={bf:.3g} (not physical), kept defaults"
            else:
                note = f"k, b: least squares does not explain the transients (R^2 {r2:.2f}), kept defaults"
        gears.append(
            GearFit(
                location=slot + 1,
                status="ok",
                tau=c.tau,
                spread_rel=c.spread_rel,
                support_s=c.support_s,
                segments=c.segments,
                k_Nm_rad=k,
                b_Nms_rad=b,
                kb_status=kb_status,
                kb_r2=r2,
                kb_engagements=used,
                note=note,
            )
        )

    rev_fit: GearFit | None = None
    if reverse is not None:
        steady_rev = steady_mask(log_ratio, usable & is_rev, period_s, st)
        support = float(steady_rev.sum() * period_s)
        if support >= st.min_support_s:
            x = log_ratio[steady_rev]
            tau_r = math.exp(float(np.median(x)))
            if np.median(ww_signed[steady_rev]) < 0:
                tau_r = -tau_r
            q75, q25 = np.percentile(x, [75, 25])
            rev_fit = GearFit(
                location=-1, status="ok", tau=tau_r, spread_rel=float((q75 - q25) / 1.349), support_s=support,
                segments=len(_runs(steady_rev)), k_Nm_rad=pr.k_reverse, b_Nms_rad=pr.b_reverse,
                note="k, b: kept defaults",
            )  # fmt: skip
        else:
            rev_fit = GearFit(
                location=-1, status="unknown", tau=pr.tau_reverse, k_Nm_rad=pr.k_reverse, b_Nms_rad=pr.b_reverse,
                support_s=support,
                note="no steady reverse segment" + (": ratio kept from the prior" if pr.tau_reverse else ""),
            )  # fmt: skip
    else:
        notes.append("no reverse light or wheel direction mapped: reverse not calibrated")

    return CalibrationResult(
        gears=tuple(gears),
        reverse=rev_fit,
        torque=tfit,
        clusters=tuple(clusters),
        rejected=tuple(rejected),
        steady_s=float(steady_fwd.sum() * period_s),
        duration_s=duration,
        notes=tuple(notes),
    )
