"""Offline input path of analyze/calibrate: any python-can log -> the gateway's decoder -> inputs on the tick grid.

Reading: python-can's readers (``can.io.MESSAGE_READERS`` by suffix, ``.gz`` of any of them), over a byte-counting
file so that a progress bar knows how far it is. A record the reader cannot parse ends the read with a problem
noted; for candump ``.log`` files (one independent frame per line) the reader resumes on the next line, so a
truncated or garbled line costs only itself.

Decoding: the gateway's own :class:`gearcan.canio.decoder.Decoder` built by ``gearcan.service.build`` from the same
config (DBC + user signals + signal map + vehicle), never a second decoder.

Ticks: the service's semantics in batch form (``gearcan.service.pipeline``): ticks t_k = t_first + k T; each input
holds its latest event (``gearcan.core.hold.hold``) and is *timed out* when its age exceeds its timeout. A tick with
a required input timed out gives no estimate (status INPUT_TIMEOUT, or INITIALISING before the first event) and the
estimator restarts afterwards; a timed-out torque or clutch is passed as NaN.
"""

from __future__ import annotations

import gzip
import io
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import can
import numpy as np

from gearcan.canio.decoder import DecodedLog, Decoder, decode_messages
from gearcan.canio.signalmap import InputSpec
from gearcan.config.service import INPUT_NAMES, ServiceConfig, load_service_config
from gearcan.core.hold import hold, tick_grid
from gearcan.core.psi import reverse_psi_batch
from gearcan.errors import InputError

FloatArray = np.ndarray

__all__ = [
    "LogRead",
    "TickInputs",
    "decode_log",
    "input_frame_ids",
    "iter_log",
    "load_service_config",
    "tick_inputs",
]


class _CountingFile(io.RawIOBase):
    """A read-only raw file that counts the bytes read (for progress)."""

    def __init__(self, f: BinaryIO) -> None:
        self._f = f
        self.count = 0

    def readable(self) -> bool:
        return True

    def readinto(self, b: Any) -> int:
        n = self._f.readinto(b)  # type: ignore[attr-defined]
        self.count += n or 0
        return n or 0

    def seekable(self) -> bool:
        return self._f.seekable()

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def close(self) -> None:
        self._f.close()
        super().close()


@dataclass
class LogRead:
    """Bookkeeping of one log read: size, bytes read so far, problems (one line each)."""

    path: Path
    size: int = 0
    counter: _CountingFile | None = None
    problems: list[str] = field(default_factory=list)
    frames: int = 0
    skipped: int = 0
    """candump lines passed over by the ID pre-filter (counted as unknown IDs, never parsed into messages)."""
    skipped_t_first: float = math.nan
    skipped_t_last: float = math.nan

    @property
    def fraction(self) -> float:
        if not self.size or self.counter is None:
            return 0.0
        return min(1.0, self.counter.count / self.size)


def _reader_class(path: Path) -> tuple[type[can.io.generic.MessageReader], bool]:
    from can.io.player import MESSAGE_READERS

    suffixes = [s.lower() for s in path.suffixes]
    gz = bool(suffixes) and suffixes[-1] == ".gz"
    suffix = suffixes[-2] if gz and len(suffixes) >= 2 else (suffixes[-1] if suffixes else "")
    cls = MESSAGE_READERS.get(suffix)
    if cls is None:
        known = ", ".join(sorted(MESSAGE_READERS))
        raise InputError(
            f"{path}: unknown log format {''.join(path.suffixes) or '(no suffix)'!r} "
            f"(python-can reads {known}, and .gz of them)"
        )
    return cls, gz


def iter_log(
    path: str | Path, state: LogRead | None = None, keep_keys: frozenset[int] | None = None
) -> Iterator[can.Message]:
    """Frames of a log, tolerant of bad records (see the module docstring); problems go to ``state.problems``.

    ``keep_keys`` (frame keys, ``gearcan.canio.dbc.frame_key``): for candump files, lines of other IDs are counted in
    ``state.skipped`` and not parsed (a whole-bus log is mostly frames nobody subscribed to); error frames and lines
    the filter cannot read are passed on to python-can's reader as they are."""
    p = Path(path)
    st = state or LogRead(path=p)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    st.size = os.path.getsize(p)
    cls, gz = _reader_class(p)
    text = issubclass(cls, can.io.generic.TextIOMessageReader)
    if not text and not issubclass(cls, can.io.generic.BinaryIOMessageReader):
        # readers that need a file name (sqlite, mf4): no progress, no resume
        try:
            with can.LogReader(str(p)) as reader:
                for msg in reader:
                    st.frames += 1
                    yield msg
        except Exception as exc:
            st.problems.append(f"{p.name}: read stopped after {st.frames} frames: {type(exc).__name__}: {exc}")
        return
    raw = open(p, "rb")  # closed in finally
    st.counter = _CountingFile(raw)
    buffered = io.BufferedReader(st.counter, buffer_size=1 << 16)
    f: Any = gzip.GzipFile(fileobj=buffered, mode="rb") if gz else buffered
    try:
        if text:
            tf = io.TextIOWrapper(f, encoding="utf-8", errors="replace", newline=None)
            resumable = cls is can.CanutilsLogReader
            lines = _LineCounter(tf, keep_keys if resumable else None, st)
            last_bad = -1
            while True:
                try:
                    reader = cls(lines)  # type: ignore[call-arg]
                    for msg in reader:
                        st.frames += 1
                        yield msg
                    break
                except (EOFError, OSError) as exc:  # truncated/corrupt compressed file, I/O error: nothing after it
                    st.problems.append(
                        f"{p.name}: read stopped at line {lines.n} after {st.frames} frames: "
                        f"{type(exc).__name__}: {exc or 'truncated'}"
                    )
                    break
                except (ValueError, IndexError, KeyError, UnicodeError) as exc:
                    where = f"line {lines.n}"
                    bad = lines.last.strip()[:60]
                    if lines.n == last_bad:  # the reader failed without consuming a line: do not spin
                        st.problems.append(f"{p.name}: {where}: read stopped ({type(exc).__name__}: {exc})")
                        break
                    last_bad = lines.n
                    if not resumable:
                        st.problems.append(
                            f"{p.name}: {where}: cannot parse {bad!r} ({type(exc).__name__}: {exc}); "
                            f"read stopped after {st.frames} frames"
                        )
                        break
                    if len(st.problems) < 20:
                        st.problems.append(f"{p.name}: {where}: skipped unparsable line {bad!r}")
                    elif len(st.problems) == 20:
                        st.problems.append(f"{p.name}: more unparsable lines skipped (not listed)")
        else:
            try:
                for msg in cls(f):  # type: ignore[call-arg]
                    st.frames += 1
                    yield msg
            except Exception as exc:  # struct.error, zlib.error, ValueError on truncated binary files
                st.problems.append(
                    f"{p.name}: read stopped after {st.frames} frames: {type(exc).__name__}: {exc or 'truncated'}"
                )
    finally:
        raw.close()


_CAN_ERR_FLAG = 0x20000000


class _LineCounter:
    """A text-file stand-in for python-can's text readers that counts lines and keeps the last one; with ``keep``
    (candump only) it drops the lines of frame IDs not in ``keep``."""

    def __init__(self, f: io.TextIOBase, keep: frozenset[int] | None = None, st: LogRead | None = None) -> None:
        self._f = f
        self.n = 0
        self.last = ""
        self.closed = False
        self._keep = keep
        self._st = st
        self._last_skipped = ""

    def __iter__(self) -> _LineCounter:
        return self

    def __next__(self) -> str:
        keep = self._keep
        if keep is None:
            line = next(self._f)
            self.n += 1
            self.last = line
            return line
        f = self._f
        st = self._st
        assert st is not None
        while True:
            try:
                line = next(f)
            except StopIteration:
                if self._last_skipped:
                    st.skipped_t_last = _candump_time(self._last_skipped)
                    self._last_skipped = ""
                raise
            self.n += 1
            self.last = line
            parts = line.split(None, 3)
            if len(parts) < 3 or "#" not in parts[2]:
                return line
            ident = parts[2].split("#", 1)[0]
            try:
                can_id = int(ident, 16)
            except ValueError:
                return line
            if can_id & _CAN_ERR_FLAG:
                return line
            key = (can_id & 0x1FFFFFFF) | (1 << 31) if len(ident) > 3 else can_id
            if key in keep:
                if self._last_skipped:
                    st.skipped_t_last = _candump_time(self._last_skipped)
                    self._last_skipped = ""
                return line
            if st.skipped == 0 and st.frames == 0:
                st.skipped_t_first = _candump_time(line)
            st.skipped += 1
            self._last_skipped = line

    def readline(self) -> str:
        line = self._f.readline()
        if line:
            self.n += 1
            self.last = line
        return line

    def read(self, *a: Any) -> str:
        return self._f.read(*a)

    def close(self) -> None:  # the readers close their file on exit; we own it
        pass

    def __enter__(self) -> _LineCounter:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def _candump_time(line: str) -> float:
    try:
        return float(line.split(None, 1)[0][1:-1])
    except (ValueError, IndexError):
        return math.nan


def decode_log(
    path: str | Path,
    decoder: Decoder,
    progress: Callable[[float], None] | None = None,
) -> tuple[DecodedLog, LogRead]:
    """Read and decode a log with the gateway's decoder. Raises InputError when the log has no frame at all, or
    none of its frames carries the required inputs (a DBC/config that does not match the log)."""
    st = LogRead(path=Path(path))
    it = iter_log(path, st, frozenset(decoder.keys))
    if progress is not None:
        it = _with_progress(it, st, progress)
    decoded = decode_messages(decoder, it)
    if st.skipped:
        decoded.n_messages += st.skipped
        decoded.bad_counts["unknown_id"] = decoded.bad_counts.get("unknown_id", 0) + st.skipped
        for t in (st.skipped_t_first, st.skipped_t_last):
            if math.isfinite(t):
                first = decoded.t_first_s
                decoded.t_first_s = t if not math.isfinite(first) else min(first, t)
                last = decoded.t_last_s
                decoded.t_last_s = t if not math.isfinite(last) else max(last, t)
    if decoded.n_messages == 0:
        raise InputError(f"{path}: no CAN frames in the log" + ("; " + "; ".join(st.problems) if st.problems else ""))
    missing = [s for s in decoder.specs if s.required and decoded.streams[s.name][0].size == 0]
    if missing:
        seen = _ids_seen(path) if decoded.n_messages < 5_000_000 else ""
        wants = ", ".join(f"{s.name} from 0x{s.message.frame_id:X} {s.message.name}" for s in missing)
        bad = {k: v for k, v in decoded.bad_counts.items() if v}
        raise InputError(
            f"{path}: none of its {decoded.n_messages} frames gave {wants} (bad input counts: {bad}); does the "
            f"DBC/config match this log?{seen}" + ("; " + "; ".join(st.problems[:3]) if st.problems else "")
        )
    return decoded, st


def _ids_seen(path: str | Path) -> str:
    ids: set[int] = set()
    try:
        for m in iter_log(path):
            ids.add(m.arbitration_id)
            if len(ids) > 40:
                break
    except InputError:
        return ""
    return " IDs in the log: " + ", ".join(f"0x{i:X}" for i in sorted(ids)[:20]) + (" ..." if len(ids) > 20 else "")


def _with_progress(it: Iterator[can.Message], st: LogRead, progress: Callable[[float], None]) -> Iterator[can.Message]:
    k = 0
    for msg in it:
        k += 1
        if k & 0x3FFF == 0:
            progress(st.fraction)
        yield msg
    progress(1.0)


def input_frame_ids(cfg: ServiceConfig) -> set[int]:
    """Arbitration IDs of every frame that carries one of the config's inputs (for ``replay --only-inputs``)."""
    from gearcan.canio.dbc import build_frame_table

    table = build_frame_table(cfg.dbc_files, cfg.user_signals, cfg.source.name)
    ids: set[int] = set()
    for inp in cfg.signals.values():
        for _role, ref in inp.signals:
            msg, _sig = table.resolve(ref, f"signals.{inp.name}", cfg.source.name)
            ids.add(msg.frame_id)
    return ids


@dataclass
class TickInputs:
    """The held inputs on the tick grid (the service's view of a recording), SI units.

    ``t_s``: ticks relative to ``t0_s`` (the first frame's timestamp); ``values[name]``, ``age_s[name]``: held
    value and its age; ``timed_out[name]``: age > timeout (or never received); ``estimate`` ticks: no required
    input timed out. ``omega_w_rad_s`` is signed when the vehicle's reverse is signed.
    """

    t0_s: float
    t_s: FloatArray
    period_s: float
    values: dict[str, FloatArray]
    age_s: dict[str, FloatArray]
    timed_out: dict[str, np.ndarray]
    stale_required: np.ndarray
    never_seen_required: np.ndarray
    omega_e_rad_s: FloatArray
    omega_w_rad_s: FloatArray
    T_e_Nm: FloatArray
    clutch: FloatArray
    reverse: FloatArray
    """The discrete output psi for the core (as ``Pipeline._reverse``): 1 backwards / reverse light on, 0 known
    forwards / light off, NaN unknown or timed out."""
    specs: tuple[InputSpec, ...]

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


def tick_inputs(decoded: DecodedLog, specs: tuple[InputSpec, ...], period_s: float, signed_reverse: bool) -> TickInputs:
    """Sample-and-hold the decoded event streams onto the tick grid (see the module docstring)."""
    t0 = decoded.t_first_s
    t_end = decoded.t_last_s
    ticks_abs = tick_grid(t0, t_end, period_s) if math.isfinite(t0) else np.zeros(0)
    # work in times relative to t0 (the same float grid the core sees)
    rel = ticks_abs - t0
    values: dict[str, FloatArray] = {}
    ages: dict[str, FloatArray] = {}
    tout: dict[str, np.ndarray] = {}
    stale = np.zeros(rel.shape[0], dtype=bool)
    init_ok = np.ones(rel.shape[0], dtype=bool)
    for spec in specs:
        t_ev, v_ev = decoded.streams[spec.name]
        v, a = hold(t_ev - t0, v_ev, rel)
        values[spec.name] = v
        ages[spec.name] = a
        to = a > spec.timeout_s + 1e-9
        tout[spec.name] = to
        if spec.required:
            stale |= to
            init_ok &= ~to | (~np.isfinite(a) & (rel <= spec.timeout_s + 1e-9))
    n = rel.shape[0]
    nan = np.full(n, np.nan)
    we = values.get("engine_speed", nan)
    ww = values.get("wheel_speed", nan)
    if signed_reverse:
        if "wheel_direction" in values:
            neg = (values["wheel_direction"] < 0) & ~tout["wheel_direction"]
            ww = np.where(neg, -ww, ww)
        elif "reverse_light" in values:
            neg = (values["reverse_light"] > 0.5) & ~tout["reverse_light"]
            ww = np.where(neg, -ww, ww)
    te = np.where(tout["engine_torque"], np.nan, values["engine_torque"]) if "engine_torque" in values else nan
    cl = np.where(tout["clutch"], np.nan, values["clutch"]) if "clutch" in values else nan
    light = np.where(tout["reverse_light"], np.nan, values["reverse_light"]) if "reverse_light" in values else nan
    d = np.where(tout["wheel_direction"], np.nan, values["wheel_direction"]) if "wheel_direction" in values else nan
    rev = reverse_psi_batch(d, light)
    return TickInputs(
        t0_s=t0, t_s=rel, period_s=period_s, values=values, age_s=ages, timed_out=tout, stale_required=stale,
        never_seen_required=init_ok & stale, omega_e_rad_s=we, omega_w_rad_s=ww, T_e_Nm=te, clutch=cl, reverse=rev,
        specs=specs,
    )  # fmt: skip


INPUT_ORDER = INPUT_NAMES
