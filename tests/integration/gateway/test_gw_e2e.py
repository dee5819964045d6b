"""E2E Profile 1 / CRC-8 SAE J1850: published test vectors and an independent bitwise implementation."""

from __future__ import annotations

import random

import pytest
from gw_helpers import crc8_bitwise, crc8_j1850_bitwise

from gearcan.canio import e2e

# AUTOSAR SWS CRC Library, CRC8 (SAE J1850) test vectors (also in autosar-e2e's test_crc.py)
CRC8_VECTORS = [
    (b"\x00\x00\x00\x00", 0x59),
    (b"\xf2\x01\x83", 0x37),
    (b"\x0f\xaa\x00\x55", 0x79),
    (b"\x00\xff\x55\x11", 0xB8),
    (b"\x33\x22\x55\xaa\xbb\xcc\xdd\xee\xff", 0xCB),
    (b"\x92\x6b\x55", 0x8C),
    (b"\xff\xff\xff\xff", 0x74),
    (b"123456789", 0x4B),  # the catalogue check value of CRC-8/SAE-J1850
]


@pytest.mark.parametrize(("data", "crc"), CRC8_VECTORS)
def test_crc8_j1850_vectors(data: bytes, crc: int) -> None:
    assert e2e.crc8_j1850(data) == crc
    assert crc8_j1850_bitwise(data) == crc


def test_crc8_chains_like_autosar() -> None:
    a, b = b"\x12\x34", b"\x56\x78\x9a"
    assert e2e.crc8_j1850(b, e2e.crc8_j1850(a), first_call=False) == e2e.crc8_j1850(a + b)


def test_p01_vectors_data_id_mode_both() -> None:
    # autosar-e2e test_p01.py: 8 zero bytes, DataID 0x123, length 7, DataIDMode BOTH
    data = bytearray(8)
    e2e.p01_protect(data, 0x123, 0)
    assert bytes(data) == b"\xcc\x00\x00\x00\x00\x00\x00\x00"
    e2e.p01_protect(data, 0x123, 1)
    assert bytes(data) == b"\x91\x01\x00\x00\x00\x00\x00\x00"
    assert e2e.p01_check(b"\xcc\x00\x00\x00\x00\x00\x00\x00", 0x123)
    assert not e2e.p01_check(b"\xcc\x10\x00\x00\x00\x00\x00\x00", 0x123)


def test_p01_against_bitwise_on_random_frames() -> None:
    rng = random.Random(7)
    for _ in range(500):
        data = bytearray(rng.randbytes(8))
        data_id = rng.randrange(0x10000)
        counter = rng.randrange(15)
        e2e.p01_protect(data, data_id, counter)
        assert data[1] & 0x0F == counter
        expected = crc8_bitwise(bytes([data_id & 0xFF, data_id >> 8]) + bytes(data[1:]))
        assert data[0] == expected
        assert e2e.p01_check(data, data_id)
        data[rng.randrange(1, 8)] ^= 1 << rng.randrange(8)  # any single bit flip is detected
        assert not e2e.p01_check(data, data_id)


def test_counter_wraps_0_to_14() -> None:
    seq = [0]
    for _ in range(30):
        seq.append(e2e.next_counter(seq[-1]))
    assert max(seq) == 14 and seq[15] == 0 and 15 not in seq
    with pytest.raises(ValueError):
        e2e.p01_protect(bytearray(8), 1, 15)
