"""The mavplan MAVLink dialect: pymavlink 2.4.50's common.xml plus upstream's newer fields.

`mavlink` is the generated pymavlink module (MAVLink class, message classes, enums). It is
generated with mavgen from the committed, patched XML next to this file (see patch_xml.py,
docs/protocol.md#1-dialect) at first import into a cache directory (generated/ here, or a
user cache dir if the package is read-only), written to a temp file and moved into place
with os.replace so that concurrent importers never see half a module. The cached module
carries the SHA-256 of the XML it came from and is regenerated when the XML changes.

MAVPLAN_DIALECT_DIR, if set, is the only cache directory used (tests use it).

Call `use_with_mavutil()` (connection.py does) so that pymavlink's mavutil connections
decode the extension fields (MISSION_ACK.opaque_id, MISSION_CURRENT.mission_id, ...).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import io
import logging
import os
import tempfile
from pathlib import Path
from types import ModuleType

os.environ["MAVLINK20"] = "1"  # MAVLink 2 before anything imports pymavlink.mavutil

log = logging.getLogger(__name__)

DIALECT_NAME = "mavplan_common"
XML_DIR = Path(__file__).resolve().parent
XML_FILES = ("common.xml", "standard.xml", "minimal.xml")
_HEADER = "# mavplan-dialect-xml-sha256: "


def _xml_digest() -> str:
    h = hashlib.sha256()
    for name in XML_FILES:
        h.update(name.encode())
        h.update((XML_DIR / name).read_bytes())
    try:
        import pymavlink

        h.update(getattr(pymavlink, "__version__", "").encode())
    except ImportError:  # pragma: no cover - pymavlink is a hard dependency
        pass
    return h.hexdigest()


def _candidate_dirs() -> list[Path]:
    override = os.environ.get("MAVPLAN_DIALECT_DIR")
    if override:
        return [Path(override)]
    dirs = [XML_DIR / "generated"]
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    dirs.append(Path(cache) / "mavplan" / "dialect")
    dirs.append(Path(tempfile.gettempdir()) / f"mavplan-dialect-{os.getuid()}")
    return dirs


def _is_current(path: Path, digest: str) -> bool:
    try:
        with path.open("r", encoding="utf-8") as f:
            return f.readline().strip() == (_HEADER + digest).strip()
    except OSError:
        return False


def _generate(out_dir: Path, digest: str) -> Path:
    """Run mavgen into a temp file in out_dir, stamp it, then atomically move it in place."""
    from pymavlink.generator import mavgen, mavparse

    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{DIALECT_NAME}.py"
    fd, tmp_name = tempfile.mkstemp(dir=out_dir, prefix=f".{DIALECT_NAME}.", suffix=".py")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        opts = mavgen.Opts(str(tmp), wire_protocol=mavparse.PROTOCOL_2_0, language="Python3",
                           validate=False)
        with contextlib.redirect_stdout(io.StringIO()):
            ok = mavgen.mavgen(opts, [str(XML_DIR / "common.xml")])
        if not ok:
            raise RuntimeError(f"mavgen failed on {XML_DIR / 'common.xml'}")
        body = tmp.read_text(encoding="utf-8")
        tmp.write_text(_HEADER + digest + "\n" + body, encoding="utf-8")
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    log.info("generated MAVLink dialect %s", target)
    return target


def _module_dir() -> Path:
    digest = _xml_digest()
    errors: list[str] = []
    for d in _candidate_dirs():
        target = d / f"{DIALECT_NAME}.py"
        if _is_current(target, digest):
            return d
        try:
            _generate(d, digest)
            return d
        except OSError as exc:
            errors.append(f"{d}: {exc}")
    raise RuntimeError("cannot write the generated MAVLink dialect: " + "; ".join(errors))


def _load() -> ModuleType:
    import pymavlink.dialects.v20 as v20

    gen_dir = str(_module_dir())
    if gen_dir not in v20.__path__:
        v20.__path__.append(gen_dir)
    return importlib.import_module(f"pymavlink.dialects.v20.{DIALECT_NAME}")


mavlink: ModuleType = _load()


def use_with_mavutil() -> ModuleType:
    """Make pymavlink.mavutil build its parsers from this dialect (process-wide, as
    mavutil.set_dialect is). Returns the mavutil module."""
    from pymavlink import mavutil

    if getattr(mavutil, "mavlink", None) is not mavlink:
        mavutil.mavlink = mavlink
        mavutil.current_dialect = DIALECT_NAME
    return mavutil


def crc_extra(msg_id: int) -> int:
    """CRC_EXTRA of a message id in this dialect (KeyError if unknown)."""
    return int(mavlink.mavlink_map[msg_id].crc_extra)


__all__ = ["DIALECT_NAME", "crc_extra", "mavlink", "use_with_mavutil"]

