"""The MAVLink parameter protocol of one component, without sockets (docs/parameters.md).

Why here: an onboard component that a ground station configures must answer
PARAM_REQUEST_LIST, PARAM_REQUEST_READ (by name and by index) and PARAM_SET exactly as the
spec says (mavlink.io/en/services/parameter.html), and the rules are easier to test without a
link. `ParamServer.handle` takes a decoded message and returns what to send back; the caller
owns the link and decides what a change means.

Value encoding. PARAM_VALUE and PARAM_SET carry every value in one float field. Two
encodings exist (mavlink.io/en/services/parameter.html#parameter-encoding):

* ``bytewise`` (PX4): an integer parameter's four bytes are copied into the float field, so
  INT32 5 travels as the float whose bit pattern is 0x00000005. QGroundControl's
  ParameterManager always reads the field this way (a mavlink_param_union_t); its ArduPilot
  firmware plugin converts ArduPilot's floats to this form before the ParameterManager sees
  them.
* ``c_cast`` (ArduPilot): every value is cast to float, INT32 5 travels as 5.0. pymavlink's
  ``param_set_send`` and MAVProxy's ``param set`` send values this way.

A server answers in the encoding of the vehicle it belongs to (what the ground station
expects of that system) and reads an incoming INT32 in either: an integral float is taken as
a cast, anything else by its bit pattern. For the small non-negative integers of an enum
parameter the two never collide (bytewise 1 is a denormal, cast 1 is 1.0).

Rejections follow PX4: a PARAM_SET of an unknown name changes nothing and is answered with a
STATUSTEXT; a known name with a bad value (NaN, out of range, not one of an enum's values, a
param_type other than the parameter's) changes nothing and is answered with a PARAM_VALUE
carrying the value in force, which is how the sender learns that the set failed. One
mismatch is taken: a REAL32 write of an INT32 parameter holding a whole number, as ArduPilot
takes it, because ArduPilot-style senders (pymavlink's ``param_set_send`` default, MAVProxy
when the system's autopilot is not PX4) give every value as REAL32.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from mavlink_bridge.dialect import mavlink

log = logging.getLogger(__name__)

PARAM_ID_LEN = 16
"""param_id is 16 chars, NUL-terminated only when shorter."""

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
ENCODINGS = ("bytewise", "c_cast")

_F32 = struct.Struct("<f")
_I32 = struct.Struct("<i")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, wire type, default and what values it accepts."""

    name: str
    type: int
    default: float
    minimum: float
    maximum: float
    description: str = ""
    special: tuple[float, ...] = ()
    """Values accepted outside [minimum, maximum] (e.g. -1 = "not set")."""
    values: tuple[int, ...] | None = None
    """For an enum (INT32): the only values accepted."""

    def __post_init__(self) -> None:
        if not 1 <= len(self.name) <= PARAM_ID_LEN or not self.name.isascii():
            raise ValueError(f"parameter name {self.name!r}: 1..16 ASCII characters")
        if self.type not in (REAL32, INT32):
            raise ValueError(f"parameter {self.name}: type must be REAL32 or INT32")
        if self.check(self.default) is not None:
            raise ValueError(f"parameter {self.name}: default {self.default} not accepted")

    def check(self, value: float) -> str | None:
        """Why `value` is not accepted, or None if it is."""
        if not math.isfinite(value):
            return "not a number"
        if self.type == INT32 and value != int(value):
            return "not an integer"
        if value in self.special:
            return None
        if self.values is not None and int(value) not in self.values:
            return f"not one of {', '.join(map(str, self.values))}"
        if not self.minimum <= value <= self.maximum:
            extra = "".join(f" or {v:g}" for v in self.special)
            return f"out of range {self.minimum:g}..{self.maximum:g}{extra}"
        return None


def encode_value(value: float, ptype: int, encoding: str) -> float:
    """The float to put in param_value for `value` of type `ptype`.

    Raises
    ------
    ValueError
        An unknown encoding.
    """
    if encoding not in ENCODINGS:
        raise ValueError(f"parameter encoding {encoding!r}: expected one of {ENCODINGS}")
    if ptype == INT32 and encoding == "bytewise":
        return float(_F32.unpack(_I32.pack(int(value)))[0])
    if ptype == INT32:
        return float(int(value))
    return float(_F32.unpack(_F32.pack(value))[0])   # what a float32 holds


def decode_value(raw: float, ptype: int) -> float:
    """The value a PARAM_SET's param_value carries, read in either encoding (see module
    docstring). A REAL32 is taken at float32 precision, 7 significant digits, so that 0.2
    typed at a ground station is 0.2 here; NaN stays NaN."""
    if ptype != INT32:
        return float(f"{raw:.7g}") if math.isfinite(raw) else float(raw)
    if math.isfinite(raw) and raw == int(raw):
        return float(raw)
    try:
        return float(_I32.unpack(_F32.pack(raw))[0])
    except (OverflowError, struct.error):
        return math.nan


def param_id_text(raw: Any) -> str:
    """param_id as text: bytes or str, cut at the first NUL, at most 16 characters."""
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).split(b"\0", 1)[0].decode("ascii", "replace")
    return str(raw).split("\0", 1)[0][:PARAM_ID_LEN]


@dataclass(frozen=True)
class ParamValue:
    """The fields of one PARAM_VALUE to send."""

    param_id: str
    param_value: float
    param_type: int
    param_count: int
    param_index: int

    def send(self, mav: Any) -> None:
        mav.param_value_send(self.param_id.encode("ascii"), self.param_value,
                             self.param_type, self.param_count, self.param_index)


@dataclass(frozen=True)
class ParamChange:
    """A PARAM_SET that took effect."""

    name: str
    old: float
    new: float


@dataclass
class Reply:
    """What one message asks the component to send, and the change it made (if any)."""

    values: list[ParamValue] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    """STATUSTEXT lines (severity WARNING) for sets that cannot be answered with a value."""
    change: ParamChange | None = None
    rejected: str = ""
    """Why a PARAM_SET changed nothing ('' if it was accepted or was no PARAM_SET)."""


Veto = Callable[[ParamChange], str | None]
"""Asked before a valid value is taken: a reason to refuse it, or None."""


class ParamServer:
    """The parameters of one component and the protocol that reads and sets them.

    Parameters
    ----------
    specs
        The parameters, in index order.
    encoding
        ``"bytewise"`` or ``"c_cast"``: how INT32 values go out (module docstring).
    veto
        Optional last word on a valid PARAM_SET (e.g. a value that is fine alone but not
        with the others).
    """

    def __init__(self, specs: Sequence[ParamSpec], encoding: str = "bytewise",
                 veto: Veto | None = None) -> None:
        if encoding not in ENCODINGS:
            raise ValueError(f"parameter encoding {encoding!r}: expected one of {ENCODINGS}")
        names = [s.name for s in specs]
        if len(set(names)) != len(names):
            raise ValueError("duplicate parameter names")
        self.specs = list(specs)
        self.encoding = encoding
        self.veto = veto
        self._index = {s.name: i for i, s in enumerate(self.specs)}
        self._values = {s.name: float(s.default) for s in self.specs}

    # ------------------------------------------------------------------ local access

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def get(self, name: str) -> float:
        return self._values[name]

    def values(self) -> dict[str, float]:
        return dict(self._values)

    def spec(self, name: str) -> ParamSpec:
        return self.specs[self._index[name]]

    def set_local(self, name: str, value: float) -> ParamValue:
        """Take a value decided elsewhere (a restore, a fleet-wide change); returns the
        PARAM_VALUE to broadcast so ground stations stay current.

        Raises
        ------
        KeyError
            An unknown name.
        ValueError
            A value the parameter does not accept.
        """
        why = self.spec(name).check(value)
        if why is not None:
            raise ValueError(f"{name} {value}: {why}")
        self._values[name] = float(value)
        return self.value_message(name)

    def value_message(self, name: str) -> ParamValue:
        spec = self.spec(name)
        return ParamValue(name, encode_value(self._values[name], spec.type, self.encoding),
                          spec.type, len(self.specs), self._index[name])

    # ------------------------------------------------------------------ protocol

    def handle(self, msg: Any) -> Reply:
        """Answer one PARAM_REQUEST_LIST, PARAM_REQUEST_READ or PARAM_SET (other messages:
        an empty Reply). The caller has checked that the message is addressed here."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return Reply([self.value_message(s.name) for s in self.specs])
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        if kind == "PARAM_SET":
            return self._set(msg)
        return Reply()

    def _read(self, msg: Any) -> Reply:
        index = int(msg.param_index)
        if index >= 0:   # by index; the name is ignored (spec)
            if index < len(self.specs):
                return Reply([self.value_message(self.specs[index].name)])
            log.debug("PARAM_REQUEST_READ of index %d: there are %d", index, len(self.specs))
            return Reply()
        name = param_id_text(msg.param_id)
        if name in self._index:
            return Reply([self.value_message(name)])
        log.debug("PARAM_REQUEST_READ of unknown parameter %r", name)
        return Reply()

    def _set(self, msg: Any) -> Reply:
        name = param_id_text(msg.param_id)
        if name not in self._index:
            text = f"unknown param: {name}"
            log.info("PARAM_SET rejected: %s", text)
            return Reply(texts=[text], rejected=text)
        spec = self.spec(name)
        ptype = int(msg.param_type)
        value = math.nan
        why: str | None
        if ptype != spec.type and not (ptype == REAL32 and spec.type == INT32):
            why = f"type {ptype}, expected {spec.type}"
        else:
            # a REAL32 write of an INT32 is a cast (ArduPilot-style senders give every value
            # as REAL32); its value must then be a whole number
            value = decode_value(float(msg.param_value), spec.type if ptype == spec.type
                                 else REAL32)
            why = spec.check(value)
            if why is None and self.veto is not None:
                why = self.veto(ParamChange(name, self._values[name], value))
        if why is not None:
            log.info("PARAM_SET %s rejected: %s", name, why)
            return Reply([self.value_message(name)], rejected=f"{name}: {why}")
        old = self._values[name]
        self._values[name] = value
        change = ParamChange(name, old, value) if value != old else None
        return Reply([self.value_message(name)], change=change)


__all__ = ["ENCODINGS", "INT32", "REAL32", "ParamChange", "ParamServer", "ParamSpec",
           "ParamValue", "Reply", "decode_value", "encode_value", "param_id_text"]
