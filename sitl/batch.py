"""Vectorised MAVLink 2 framing: the same message for many vehicles in a few numpy operations.

At PX4's onboard rates (GLOBAL_POSITION_INT 50 Hz, ATTITUDE 100 Hz; MAVLINK.md section 4.3)
a fleet of 100 vehicles at 5x real time sends ~50,000 frames a second; encoding each one
with Python code costs more than the simulation itself. The X.25 CRC MAVLink uses (CRC-16/
MCRF4XX) is affine over GF(2): crc(data) = crc(0xFFFF, zeros) XOR the XOR over positions j
of T[k_j][byte_j], where k_j is the number of bytes after position j. With T tabulated once,
the CRCs of n frames are one fancy-index and one XOR reduction. Trailing-zero truncation of
MAVLink 2 payloads is done per row (a zero byte contributes nothing to the linear part, so
only the length and the affine constant depend on it). The frames are byte-identical to
pymavlink's (tests/sitl/test_wire.py checks).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

MAX_CRC_BYTES = 9 + 255 + 1  # header after magic + longest payload + CRC_EXTRA

U8 = npt.NDArray[np.uint8]


def _crc_byte(crc: npt.NDArray[np.uint32], b: npt.NDArray[np.uint32]) -> npt.NDArray[np.uint32]:
    """pymavlink's x25crc.accumulate for one byte, vectorised."""
    tmp = (b ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


def _tables() -> tuple[npt.NDArray[np.uint16], npt.NDArray[np.uint16]]:
    """T[k][b]: linear CRC part of byte b followed by k zero bytes; INIT[n]: CRC of n zero
    bytes from the initial value 0xFFFF."""
    t = np.zeros((MAX_CRC_BYTES, 256), dtype=np.uint32)
    zero = np.zeros(256, dtype=np.uint32)
    cur = _crc_byte(np.zeros(256, dtype=np.uint32), np.arange(256, dtype=np.uint32))
    for k in range(MAX_CRC_BYTES):
        t[k] = cur
        cur = _crc_byte(cur, zero)
    init = np.zeros(MAX_CRC_BYTES + 1, dtype=np.uint32)
    c = np.array([0xFFFF], dtype=np.uint32)
    z1 = np.zeros(1, dtype=np.uint32)
    init[0] = 0xFFFF
    for n in range(1, MAX_CRC_BYTES + 1):
        c = _crc_byte(c, z1)
        init[n] = c[0]
    return t.astype(np.uint16), init.astype(np.uint16)


T_CRC, INIT_CRC = _tables()


def frames(msgid: int, crc_extra: int, payload: U8, seqs: npt.NDArray[np.integer],
           sysids: npt.NDArray[np.integer], compids: npt.NDArray[np.integer]) -> list[bytes]:
    """MAVLink 2 frames (unsigned) for each row of `payload` (n, P) uint8."""
    n, plen = payload.shape
    if n == 0:
        return []
    nz = payload != 0
    last = plen - np.argmax(nz[:, ::-1], axis=1)
    length = np.where(nz.any(axis=1), last, 1).astype(np.int64)
    buf = np.zeros((n, 10 + plen + 2), dtype=np.uint8)
    buf[:, 0] = 0xFD
    buf[:, 1] = length
    buf[:, 4] = seqs
    buf[:, 5] = sysids
    buf[:, 6] = compids
    buf[:, 7] = msgid & 0xFF
    buf[:, 8] = (msgid >> 8) & 0xFF
    buf[:, 9] = msgid >> 16
    buf[:, 10:10 + plen] = payload
    ncrc = 9 + length + 1  # bytes under the CRC: header after magic, payload, CRC_EXTRA
    pos = np.arange(9 + plen)
    k = np.clip(ncrc[:, None] - 1 - pos[None, :], 0, None)
    data = buf[:, 1:10 + plen]
    lin = np.bitwise_xor.reduce(T_CRC[k, data], axis=1)
    crc = lin ^ INIT_CRC[ncrc] ^ T_CRC[0][crc_extra]
    rows = np.arange(n)
    buf[rows, 10 + length] = crc & 0xFF
    buf[rows, 11 + length] = crc >> 8
    ends = (12 + length).tolist()
    return [buf[i, :e].tobytes() for i, e in enumerate(ends)]


GPI_DTYPE = np.dtype([("time_boot_ms", "<u4"), ("lat", "<i4"), ("lon", "<i4"), ("alt", "<i4"),
                      ("relative_alt", "<i4"), ("vx", "<i2"), ("vy", "<i2"), ("vz", "<i2"),
                      ("hdg", "<u2")])
ATT_DTYPE = np.dtype([("time_boot_ms", "<u4"), ("roll", "<f4"), ("pitch", "<f4"),
                      ("yaw", "<f4"), ("rollspeed", "<f4"), ("pitchspeed", "<f4"),
                      ("yawspeed", "<f4")])
