"""Read and write a :class:`pwl.system.packing.Packing` as a JSON file ("pwl.system.packing").

Contract
--------
* :func:`save_packing` writes a packing so that :func:`load_packing` returns
  the same packing **bit for bit**: every float is written with Python's
  ``repr`` (the shortest string that round-trips, ``-0.0`` included), NaN and
  infinities are never written, and the file is replaced atomically (a
  temporary file in the same directory, then :func:`os.replace`).
* In the file a wall is a name ("left", "right", "bottom", "top"); in memory
  it is the negative code of :class:`pwl.system.contacts.Wall`.
* :func:`load_packing` / :func:`packing_from_dict` validate everything and
  raise :class:`pwl.errors.PwlInputError` naming the offending field (e.g.
  ``"disks[3].r"``) with a hint on how to fix it.  ``dn`` and ``dt`` are
  authoritative state (they may come from another code): they are checked for
  finiteness but never recomputed from the geometry.
* The format is documented key by key in ``docs/formats.md``.
"""
from __future__ import annotations

import json
import math
import os
import secrets
from pathlib import Path
from typing import Any

import numpy as np

from pwl.errors import PwlInputError
from pwl.system.contacts import WALL_NAMES, wall_code
from pwl.system.packing import Box, Material, Packing

__all__ = ["FORMAT", "FORMAT_VERSION", "save_packing", "load_packing",
           "packing_to_dict", "packing_from_dict"]

#: Value of the ``"format"`` key.
FORMAT = "pwl.packing"
#: Highest format version this pwl reads (and the one it writes).
FORMAT_VERSION = 1

_TOP_KEYS = ("format", "version", "pressure", "box", "material", "disks", "contacts")
_OPTIONAL_TOP_KEYS = ("meta",)
_BOX_KEYS = ("x_left", "x_right", "y_bottom", "y_top")
_MATERIAL_KEYS = ("kn", "kt", "mu", "mu_wall")
_DISK_KEYS = ("x", "y", "r")
_OPTIONAL_DISK_KEYS = ("rattler",)
_CONTACT_KEYS = ("i", "j", "dn", "dt")
_WALL_NAME_LIST = tuple(WALL_NAMES[code] for code in sorted(WALL_NAMES, reverse=True))
_WALL_HINT = "a disk index (int) or one of " + ", ".join(f'"{n}"' for n in _WALL_NAME_LIST)


# ----------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------

def _finite(value: Any, field: str) -> float:
    """``value`` as a Python float, refusing NaN and infinities (for writing)."""
    x = float(value)
    if not math.isfinite(x):
        raise PwlInputError(field, f"cannot write a non-finite value ({x!r})",
                            "the pwl.packing format stores finite numbers only")
    return x


def _jsonable(value: Any, field: str) -> Any:
    """Convert free-form ``meta`` content to plain JSON types (numpy included)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _finite(value, field)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist(), field)
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise PwlInputError(f"{field}.{k!r}", "meta keys must be strings",
                                    "use str keys in meta")
            out[k] = _jsonable(v, f"{field}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, f"{field}[{n}]") for n, v in enumerate(value)]
    raise PwlInputError(field, f"cannot store a {type(value).__name__} in meta",
                        "meta holds only JSON values: str, int, float, bool, None, "
                        "lists and dicts (numpy scalars and arrays are converted)")


def packing_to_dict(packing: Packing) -> dict:
    """The JSON document of a packing, as plain Python objects.

    Floats are Python floats (bit-identical to the arrays), ints are Python
    ints, walls are names.

    Raises
    ------
    PwlInputError
        If a value cannot be stored (NaN, infinity, non-JSON meta content).
    """
    pos = np.asarray(packing.positions)
    radii = np.asarray(packing.radii)
    rattler = np.asarray(packing.rattler)
    ci = np.asarray(packing.contacts_i)
    cj = np.asarray(packing.contacts_j)
    dn = np.asarray(packing.dn)
    dt = np.asarray(packing.dt)
    n = radii.shape[0]
    m = ci.shape[0]
    if pos.shape != (n, 2) or rattler.shape != (n,):
        raise PwlInputError("disks", f"inconsistent shapes: positions {pos.shape}, "
                            f"radii {radii.shape}, rattler {rattler.shape}",
                            "positions must be (N, 2), radii and rattler (N,)")
    if cj.shape != (m,) or dn.shape != (m,) or dt.shape != (m,):
        raise PwlInputError("contacts", f"inconsistent shapes: contacts_i {ci.shape}, "
                            f"contacts_j {cj.shape}, dn {dn.shape}, dt {dt.shape}",
                            "all four contact arrays must be (M,)")
    box, mat = packing.box, packing.material
    disks = []
    for k in range(n):
        disks.append({"x": _finite(pos[k, 0], f"disks[{k}].x"),
                      "y": _finite(pos[k, 1], f"disks[{k}].y"),
                      "r": _finite(radii[k], f"disks[{k}].r"),
                      "rattler": bool(rattler[k])})
    contacts = []
    for a in range(m):
        j = int(cj[a])
        if j < 0:
            if j not in WALL_NAMES:
                raise PwlInputError(f"contacts[{a}].j", f"unknown wall code {j}",
                                    "wall codes are those of pwl.system.contacts.Wall")
            j_out: int | str = WALL_NAMES[j]
        else:
            j_out = j
        contacts.append({"i": int(ci[a]), "j": j_out,
                         "dn": _finite(dn[a], f"contacts[{a}].dn"),
                         "dt": _finite(dt[a], f"contacts[{a}].dt")})
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "pressure": _finite(packing.pressure, "pressure"),
        "box": {k: _finite(getattr(box, k), f"box.{k}") for k in _BOX_KEYS},
        "material": {k: _finite(getattr(mat, k), f"material.{k}") for k in _MATERIAL_KEYS},
        "disks": disks,
        "contacts": contacts,
        "meta": _jsonable(dict(packing.meta or {}), "meta"),
    }


def _dumps(obj: Any) -> str:
    return json.dumps(obj, allow_nan=False, ensure_ascii=False)


def _document_text(doc: dict) -> str:
    """Readable JSON: scalars and small objects on one line, one disk/contact a line."""
    lines = ["{"]
    items = list(doc.items())
    for n, (key, value) in enumerate(items):
        comma = "," if n < len(items) - 1 else ""
        if key in ("disks", "contacts"):
            if not value:
                lines.append(f"  {_dumps(key)}: []{comma}")
            else:
                lines.append(f"  {_dumps(key)}: [")
                lines.extend(f"    {_dumps(v)}," for v in value[:-1])
                lines.append(f"    {_dumps(value[-1])}")
                lines.append(f"  ]{comma}")
        elif key == "meta" and value:
            lines.append(f"  {_dumps(key)}: {{")
            entries = [f"    {_dumps(k)}: {_dumps(v)}" for k, v in value.items()]
            lines.append(",\n".join(entries))
            lines.append(f"  }}{comma}")
        else:
            lines.append(f"  {_dumps(key)}: {_dumps(value)}{comma}")
    lines.append("}")
    return "\n".join(lines) + "\n"


def save_packing(packing: Packing, path: str | os.PathLike) -> None:
    """Write ``packing`` to ``path`` in the "pwl.packing" JSON format.

    The packing is validated first (the same rules as :func:`load_packing`),
    so a file written by pwl can always be read back.  The write is atomic:
    a reader sees either the old file or the complete new one.

    Raises
    ------
    PwlInputError
        If the packing breaks a rule of the format (the message names the field).
    """
    path = Path(path)
    doc = packing_to_dict(packing)
    packing_from_dict(doc)  # never write a file that load_packing would refuse
    text = _document_text(doc)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.json.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


# ----------------------------------------------------------------------------
# reading and validation
# ----------------------------------------------------------------------------

def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _describe(value: Any) -> str:
    """Type and value for an error message (``null`` alone for None)."""
    return "null" if value is None else f"{_type_name(value)} {value!r}"


def _object(value: Any, field: str, required: tuple, optional: tuple = ()) -> dict:
    """Check that ``value`` is an object with exactly the allowed keys."""
    if not isinstance(value, dict):
        raise PwlInputError(field, f"must be a JSON object, got {_type_name(value)}",
                            "write it as {" + ", ".join(f'"{k}": ...' for k in required) + "}")
    for k in required:
        if k not in value:
            name = f"{field}.{k}" if field else k
            raise PwlInputError(name, "missing key", f'add "{k}"')
    allowed = set(required) | set(optional)
    for k in value:
        if k not in allowed:
            name = f"{field}.{k}" if field else str(k)
            raise PwlInputError(name, "unknown key",
                                "remove it (or misspelt? allowed keys: "
                                + ", ".join(list(required) + list(optional))
                                + "; free-form data goes in meta)")
    return value


def _number(value: Any, field: str) -> float:
    """A finite JSON number (int or float, not bool) as a Python float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PwlInputError(field, f"must be a number, got {_type_name(value)}",
                            "write a finite decimal number")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise PwlInputError(field, f"must be finite, got {value!r}",
                            "NaN and Infinity are not allowed; write a finite number")
    return x


def _integer(value: Any, field: str, hint: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise PwlInputError(field, f"must be an integer, got {_describe(value)}",
                            hint)
    return value


def _check(cond: bool, field: str, problem: str, fix: str) -> None:
    if not cond:
        raise PwlInputError(field, problem, fix)


def packing_from_dict(doc: Any) -> Packing:
    """Validate a parsed "pwl.packing" document and build the :class:`Packing`.

    Disk-disk contacts given with ``i > j`` are stored with ``i`` and ``j``
    swapped (the in-memory convention is ``i < j``); ``dn`` and ``dt`` are
    unchanged by the swap (see docs/formats.md).

    Raises
    ------
    PwlInputError
        On the first broken rule; its ``field`` names the offending key.
    """
    if not isinstance(doc, dict):
        raise PwlInputError("(document)", f"must be a JSON object, got {_type_name(doc)}",
                            'a pwl.packing file starts with {"format": "pwl.packing", ...}')
    # format and version first, so a newer file gets the right message
    if "format" not in doc:
        raise PwlInputError("format", "missing key",
                            'add "format": "pwl.packing" (is this a pwl packing file?)')
    _check(doc["format"] == FORMAT, "format",
           f"expected {FORMAT!r}, got {doc['format']!r}",
           "this is not a pwl packing file; pass a file written by pwl.io.save_packing")
    if "version" not in doc:
        raise PwlInputError("version", "missing key", f'add "version": {FORMAT_VERSION}')
    version = doc["version"]
    _integer(version, "version", f'write "version": {FORMAT_VERSION}')
    _check(version <= FORMAT_VERSION, "version",
           f"version too new: file has {version}, this pwl reads <= {FORMAT_VERSION}",
           "upgrade pwl")
    _check(version >= 1, "version", f"must be >= 1, got {version}",
           f'write "version": {FORMAT_VERSION}')
    _object(doc, "", _TOP_KEYS, _OPTIONAL_TOP_KEYS)

    pressure = _number(doc["pressure"], "pressure")
    _check(pressure > 0, "pressure", f"must be > 0, got {pressure!r}",
           "the confining pressure P0 is a positive stress")

    b = _object(doc["box"], "box", _BOX_KEYS)
    bv = {k: _number(b[k], f"box.{k}") for k in _BOX_KEYS}
    _check(bv["x_right"] > bv["x_left"], "box.x_right",
           f"must be > box.x_left, got x_left={bv['x_left']!r}, x_right={bv['x_right']!r}",
           "the walls overlap or are inverted; swap or correct them")
    _check(bv["y_top"] > bv["y_bottom"], "box.y_top",
           f"must be > box.y_bottom, got y_bottom={bv['y_bottom']!r}, y_top={bv['y_top']!r}",
           "the walls overlap or are inverted; swap or correct them")
    box = Box(**bv)

    mt = _object(doc["material"], "material", _MATERIAL_KEYS)
    mv = {k: _number(mt[k], f"material.{k}") for k in _MATERIAL_KEYS}
    _check(mv["kn"] > 0, "material.kn", f"must be > 0, got {mv['kn']!r}",
           "the normal spring constant is positive")
    for name in ("kt", "mu", "mu_wall"):
        _check(mv[name] >= 0, f"material.{name}", f"must be >= 0, got {mv[name]!r}",
               "use 0 for no tangential spring / frictionless contacts")
    material = Material(**mv)

    disks = doc["disks"]
    _check(isinstance(disks, list), "disks", f"must be a list, got {_type_name(disks)}",
           'write "disks": [{"x": ..., "y": ..., "r": ..., "rattler": false}, ...]')
    _check(len(disks) > 0, "disks", "empty disk list", "a packing needs at least one disk")
    n = len(disks)
    positions = np.empty((n, 2), dtype=np.float64)
    radii = np.empty(n, dtype=np.float64)
    rattler = np.zeros(n, dtype=bool)
    for k, d in enumerate(disks):
        f = f"disks[{k}]"
        _object(d, f, _DISK_KEYS, _OPTIONAL_DISK_KEYS)
        x = _number(d["x"], f"{f}.x")
        y = _number(d["y"], f"{f}.y")
        r = _number(d["r"], f"{f}.r")
        _check(r > 0, f"{f}.r", f"radius must be > 0, got {r!r}", "give every disk a positive radius")
        _check(box.x_left <= x <= box.x_right, f"{f}.x",
               f"centre x={x!r} outside the box [{box.x_left!r}, {box.x_right!r}]",
               "move the disk inside the box or widen the box")
        _check(box.y_bottom <= y <= box.y_top, f"{f}.y",
               f"centre y={y!r} outside the box [{box.y_bottom!r}, {box.y_top!r}]",
               "move the disk inside the box or heighten the box")
        rat = d.get("rattler", False)
        _check(isinstance(rat, bool), f"{f}.rattler",
               f"must be true or false, got {_describe(rat)}",
               "write true or false (JSON booleans, unquoted)")
        positions[k] = (x, y)
        radii[k] = r
        rattler[k] = rat

    contacts = doc["contacts"]
    _check(isinstance(contacts, list), "contacts",
           f"must be a list, got {_type_name(contacts)}",
           'write "contacts": [{"i": 0, "j": 1, "dn": ..., "dt": ...}, ...] (or [])')
    m = len(contacts)
    ci = np.empty(m, dtype=np.int64)
    cj = np.empty(m, dtype=np.int64)
    dn = np.empty(m, dtype=np.float64)
    dt = np.empty(m, dtype=np.float64)
    seen: dict[tuple[int, int], int] = {}
    for a, c in enumerate(contacts):
        f = f"contacts[{a}]"
        _object(c, f, _CONTACT_KEYS)
        i = _integer(c["i"], f"{f}.i", f"i is a disk index in 0..{n - 1}")
        _check(0 <= i < n, f"{f}.i", f"disk index {i} out of range 0..{n - 1}",
               f"there are {n} disks")
        jv = c["j"]
        if isinstance(jv, str):
            _check(jv in _WALL_NAME_LIST, f"{f}.j", f"unknown wall name {jv!r}",
                   "j is " + _WALL_HINT)
            j = wall_code(jv)
        else:
            j = _integer(jv, f"{f}.j", "j is " + _WALL_HINT)
            _check(0 <= j < n, f"{f}.j", f"disk index {j} out of range 0..{n - 1}",
                   f"there are {n} disks; walls are written by name: "
                   + ", ".join(f'"{w}"' for w in _WALL_NAME_LIST))
            _check(i != j, f"{f}.j", f"a disk cannot touch itself (i == j == {i})",
                   "remove this contact or correct i or j")
            if j < i:
                i, j = j, i
        key = (i, j)
        if key in seen:
            other = seen[key]
            raise PwlInputError(f"{f}", f"duplicate contact pair: same bodies as contacts[{other}]",
                                "list each pair of bodies once")
        seen[key] = a
        ci[a], cj[a] = i, j
        dn[a] = _number(c["dn"], f"{f}.dn")
        dt[a] = _number(c["dt"], f"{f}.dt")

    meta = doc.get("meta", {})
    _check(isinstance(meta, dict), "meta", f"must be a JSON object, got {_type_name(meta)}",
           'write "meta": {...} or leave it out')
    _check_meta(meta, "meta")

    return Packing(positions=positions, radii=radii, rattler=rattler, box=box,
                   material=material, pressure=pressure, contacts_i=ci, contacts_j=cj,
                   dn=dn, dt=dt, meta=meta)


def _check_meta(value: Any, field: str) -> None:
    """Free-form, but no NaN/Infinity (the file could not be written back)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise PwlInputError(field, f"must be finite, got {value!r}",
                            "NaN and Infinity are not allowed; use null or a string")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_meta(v, f"{field}.{k}")
    elif isinstance(value, list):
        for n, v in enumerate(value):
            _check_meta(v, f"{field}[{n}]")


def _no_duplicate_keys(pairs: list) -> dict:
    out = {}
    for k, v in pairs:
        if k in out:
            raise PwlInputError(str(k), "key appears twice in the same JSON object",
                                "keep only one of them")
        out[k] = v
    return out


def load_packing(path: str | os.PathLike) -> Packing:
    """Read and validate a "pwl.packing" JSON file.

    Raises
    ------
    PwlInputError
        If the file cannot be read, is not JSON, or breaks a rule of the
        format; the message names the field and the file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise PwlInputError(str(path), f"not a UTF-8 text file ({exc.reason})",
                            "pass a JSON file written by pwl.io.save_packing") from None
    except OSError as exc:
        raise PwlInputError(str(path), f"cannot read the file: {exc.strerror or exc}",
                            "check the path and permissions") from None
    try:
        doc = json.loads(text, object_pairs_hook=_no_duplicate_keys)
        return packing_from_dict(doc)
    except json.JSONDecodeError as exc:
        raise PwlInputError(str(path), f"not valid JSON: {exc.msg} at line {exc.lineno} "
                            f"column {exc.colno}",
                            "pass a JSON file written by pwl.io.save_packing") from None
    except RecursionError:
        raise PwlInputError(str(path), "not valid JSON: nested too deeply",
                            "pass a JSON file written by pwl.io.save_packing") from None
    except PwlInputError as exc:
        raise PwlInputError(exc.field, f"{exc.problem} [in {path}]", exc.fix) from None
