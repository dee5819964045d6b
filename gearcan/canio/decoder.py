"""Decoding CAN frames into observer-input updates (streaming) and into per-input event streams (batch, offline).

Checks in order, each bad frame counted once per kind (:class:`BadInput`): error frame, remote frame (skipped
before any lookup), unknown ID, short/long DLC (against the DBC length), timestamp going backwards (per ID; after
``RESYNC_AFTER`` backwards frames in a row the new time base is accepted), decode error; then per input:
flagged invalid (qualifier bit, fault bit or an ``invalid_raw`` code), physically absurd (NaN, out of limits).
Values are decoded raw (``scaling=False, decode_choices=False``) and scaled here, so scale/offset overrides and raw
invalid codes need no second decode.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import can
import numpy as np

from gearcan.config.service import INPUT_NAMES

from .dbc import frame_key
from .signalmap import WHEEL_SPEED, InputSpec

RESYNC_AFTER = 3


class BadInput(enum.IntEnum):
    """Kinds of bad input, counted and never turned into a gear."""

    ERROR_FRAME = 0
    REMOTE_FRAME = 1
    UNKNOWN_ID = 2
    SHORT_DLC = 3
    LONG_DLC = 4
    DECODE_ERROR = 5
    ABSURD_VALUE = 6
    FLAGGED_INVALID = 7
    TIME_BACKWARDS = 8

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True)
class _Plan:
    message: object
    length: int
    specs: tuple[InputSpec, ...]


class Decoder:
    """Streaming decoder: ``decode(msg)`` -> list of ``(input index, SI value)``; bad input is counted.

    ``bad_counts[kind]`` counts frames (or input values) per :class:`BadInput`; ``last_bad`` is the last
    ``(kind, input index or -1)`` seen by the most recent ``decode`` call (reset each call, for the pipeline).
    """

    def __init__(self, specs: Iterable[InputSpec]) -> None:
        self.specs = tuple(specs)
        plans: dict[int, list[InputSpec]] = {}
        for spec in self.specs:
            plans.setdefault(spec.key, []).append(spec)
        self._plans = {
            key: _Plan(message=specs[0].message, length=specs[0].message.length, specs=tuple(specs))
            for key, specs in plans.items()
        }
        self._last_ts: dict[int, float] = {}
        self._backwards_run: dict[int, int] = {}
        self.bad_counts = [0] * len(BadInput)
        self.bad_inputs: list[tuple[BadInput, int]] = []
        """(kind, input index) of the per-input problems of the most recent decode call."""
        self.frame_bad: BadInput | None = None
        """Frame-level problem of the most recent decode call (None when the frame decoded)."""

    @property
    def keys(self) -> tuple[int, ...]:
        return tuple(self._plans)

    def can_filters(self) -> list[dict[str, object]]:
        """python-can receive filters matching exactly the subscribed frames."""
        out: list[dict[str, object]] = []
        for plan in self._plans.values():
            m = plan.message
            ext = bool(m.is_extended_frame)  # type: ignore[attr-defined]
            out.append({"can_id": m.frame_id, "can_mask": 0x1FFFFFFF if ext else 0x7FF, "extended": ext})  # type: ignore[attr-defined]
        return out

    def reset(self) -> None:
        self._last_ts.clear()
        self._backwards_run.clear()

    def _bad(self, kind: BadInput) -> list[tuple[int, float]]:
        self.bad_counts[kind] += 1
        self.frame_bad = kind
        return []

    def decode(self, msg: can.Message) -> list[tuple[int, float]]:
        """Updates ``(input index, value)`` carried by ``msg`` (empty for bad or irrelevant frames)."""
        self.bad_inputs = []
        self.frame_bad = None
        if msg.is_error_frame:
            return self._bad(BadInput.ERROR_FRAME)
        if msg.is_remote_frame:
            return self._bad(BadInput.REMOTE_FRAME)
        key = msg.arbitration_id | (1 << 31) if msg.is_extended_id else msg.arbitration_id
        plan = self._plans.get(key)
        if plan is None:
            return self._bad(BadInput.UNKNOWN_ID)
        data = msg.data
        n = len(data)
        if n < plan.length:
            return self._bad(BadInput.SHORT_DLC)
        if n > plan.length:
            return self._bad(BadInput.LONG_DLC)
        ts = msg.timestamp
        last = self._last_ts.get(key)
        if last is not None and ts < last:
            run = self._backwards_run.get(key, 0) + 1
            if run < RESYNC_AFTER:
                self._backwards_run[key] = run
                return self._bad(BadInput.TIME_BACKWARDS)
        self._backwards_run[key] = 0
        self._last_ts[key] = ts
        try:
            raw = plan.message.decode(bytes(data), decode_choices=False, scaling=False)  # type: ignore[attr-defined]
        except Exception:  # cantools DecodeError, bitstruct errors: a frame we cannot read
            return self._bad(BadInput.DECODE_ERROR)
        out: list[tuple[int, float]] = []
        for spec in plan.specs:
            value = self._value(spec, raw)
            if isinstance(value, BadInput):
                self.bad_counts[value] += 1
                self.bad_inputs.append((value, spec.index))
            else:
                out.append((spec.index, value))
        return out

    @staticmethod
    def _value(spec: InputSpec, raw: dict[str, float]) -> float | BadInput:
        if spec.valid is not None and raw.get(spec.valid.name) != 1:
            return BadInput.FLAGGED_INVALID
        for f in spec.faults:
            if raw.get(f.name, 0) != 0:
                return BadInput.FLAGGED_INVALID
        if spec.values is not None:
            r = raw[spec.uses[0].signal.name]
            if spec.invalid_raw and r in spec.invalid_raw:
                return BadInput.FLAGGED_INVALID
            v = spec.values.get(int(r))
            if v is None:
                if spec.name == "reference_gear":
                    return math.nan  # reference not available: a valid 'unknown'
                if spec.name == "wheel_direction":
                    return 0.0
                return BadInput.ABSURD_VALUE
            return v
        total = 0.0
        count = 0
        lo = spec.lo_si
        hi = spec.hi_si
        for use in spec.uses:
            r = raw[use.signal.name]
            if spec.invalid_raw and r in spec.invalid_raw:
                return BadInput.FLAGGED_INVALID
            v = (r * use.scale + use.offset) * use.factor
            if not lo <= v <= hi:  # also rejects NaN
                return BadInput.ABSURD_VALUE
            if use.role in spec.combine_roles:
                total += v
                count += 1
        return total / count if count > 1 else total


@dataclass
class DecodedLog:
    """Batch decode result: per input name the event stream ``(t_s, value)``, plus counts."""

    streams: dict[str, tuple[np.ndarray, np.ndarray]]
    bad_counts: dict[str, int]
    n_messages: int = 0
    n_used: int = 0
    """Frames that produced at least one input update."""
    t_first_s: float = math.nan
    t_last_s: float = math.nan
    specs: tuple[InputSpec, ...] = field(default=())


def decode_messages(decoder: Decoder, messages: Iterable[can.Message]) -> DecodedLog:
    """Decode a recording (``msg.timestamp`` is the time base) into per-input event streams."""
    decoder.reset()
    ts: dict[int, list[float]] = {s.index: [] for s in decoder.specs}
    vs: dict[int, list[float]] = {s.index: [] for s in decoder.specs}
    n = used = 0
    t_first = t_last = math.nan
    for msg in messages:
        n += 1
        t = float(msg.timestamp)
        if n == 1:
            t_first = t
        t_last = t if math.isnan(t_last) else max(t_last, t)
        updates = decoder.decode(msg)
        if updates:
            used += 1
            for idx, value in updates:
                ts[idx].append(t)
                vs[idx].append(value)
    streams = {}
    for spec in decoder.specs:
        t_arr = np.asarray(ts[spec.index], dtype=np.float64)
        v_arr = np.asarray(vs[spec.index], dtype=np.float64)
        streams[spec.name] = (t_arr, v_arr)
    counts = {kind.label: decoder.bad_counts[kind] for kind in BadInput}
    return DecodedLog(
        streams=streams,
        bad_counts=counts,
        n_messages=n,
        n_used=used,
        t_first_s=t_first,
        t_last_s=t_last,
        specs=decoder.specs,
    )


def signed_wheel_speed(omega_w_rad_s: np.ndarray, direction: np.ndarray | None, reverse_light: np.ndarray | None):
    """omega_w with the sign of travel: negative where direction == -1 (or, without direction, reverse light on)."""
    w = np.asarray(omega_w_rad_s, dtype=np.float64)
    if direction is not None:
        return np.where(np.asarray(direction) < 0, -w, w)
    if reverse_light is not None:
        return np.where(np.asarray(reverse_light) > 0.5, -w, w)
    return w


__all__ = ["BadInput", "DecodedLog", "Decoder", "INPUT_NAMES", "WHEEL_SPEED", "decode_messages", "frame_key"]
