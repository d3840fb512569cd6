#!/usr/bin/env python3
"""Checks fieldpilot's MAVLink dialect XML for the mistakes mavgen and mavlink-bindgen
would only report later: duplicate or out-of-range ids, bad names, unknown field types,
unknown enums, missing descriptions, and over-long payloads. Standard library only.

Usage: python3 tools/check_dialect.py dialects/fieldpilot.xml
"""
import re
import sys
import xml.etree.ElementTree as ET

ID_RANGE = range(52500, 52600)
BASE_TYPES = {
    "char": 1, "int8_t": 1, "uint8_t": 1, "uint8_t_mavlink_version": 1,
    "int16_t": 2, "uint16_t": 2, "int32_t": 4, "uint32_t": 4, "float": 4,
    "int64_t": 8, "uint64_t": 8, "double": 8,
}
NAME = re.compile(r"^[A-Z][A-Z0-9_]*$")
FIELD = re.compile(r"^[a-z][a-z0-9_]*$")
ARRAY = re.compile(r"^([a-z0-9_]+)\[(\d+)\]$")


def field_size(t):
    m = ARRAY.match(t)
    if m:
        base, n = m.group(1), int(m.group(2))
        if base not in BASE_TYPES or n < 1:
            return None
        return BASE_TYPES[base] * n
    return BASE_TYPES.get(t)


def check(path):
    errors = []
    root = ET.parse(path).getroot()
    if root.tag != "mavlink":
        return [f"{path}: root element must be <mavlink>"]
    includes = [i.text for i in root.findall("include")]
    if "common.xml" not in includes:
        errors.append("the dialect must include common.xml")
    enums = set()
    for e in root.iter("enum"):
        name = e.get("name", "")
        if not NAME.match(name):
            errors.append(f"enum {name!r}: names are UPPER_SNAKE_CASE")
        if e.find("description") is None:
            errors.append(f"enum {name}: no description")
        values = set()
        for entry in e.findall("entry"):
            v = entry.get("value")
            if v in values:
                errors.append(f"enum {name}: value {v} used twice")
            values.add(v)
            if not entry.get("name", "").startswith(name + "_"):
                errors.append(f"enum {name}: entry {entry.get('name')} must start with {name}_")
            if entry.find("description") is None:
                errors.append(f"enum {name}: entry {entry.get('name')} has no description")
        enums.add(name)
    ids, names = set(), set()
    messages = root.findall("messages/message")
    if not messages:
        errors.append("no messages")
    for m in messages:
        name = m.get("name", "")
        try:
            mid = int(m.get("id", ""))
        except ValueError:
            errors.append(f"message {name}: id is not an integer")
            continue
        if mid not in ID_RANGE:
            errors.append(f"message {name}: id {mid} outside fieldpilot's range {ID_RANGE.start}-{ID_RANGE.stop - 1}")
        if mid in ids:
            errors.append(f"message {name}: id {mid} used twice")
        if name in names:
            errors.append(f"message {name}: name used twice")
        ids.add(mid)
        names.add(name)
        if not NAME.match(name) or not name.startswith("FIELDPILOT_"):
            errors.append(f"message {name}: names are UPPER_SNAKE_CASE and start with FIELDPILOT_")
        if m.find("description") is None:
            errors.append(f"message {name}: no description")
        payload, seen = 0, set()
        for f in m.findall("field"):
            fname, ftype = f.get("name", ""), f.get("type", "")
            if not FIELD.match(fname) or fname in seen:
                errors.append(f"message {name}: bad or repeated field name {fname!r}")
            seen.add(fname)
            size = field_size(ftype)
            if size is None:
                errors.append(f"message {name}.{fname}: unknown type {ftype!r}")
            else:
                payload += size
            if f.get("enum") and f.get("enum") not in enums:
                errors.append(f"message {name}.{fname}: enum {f.get('enum')} is not defined here")
            if not (f.text or "").strip():
                errors.append(f"message {name}.{fname}: no description")
        if payload > 255:
            errors.append(f"message {name}: payload {payload} bytes exceeds 255")
    return errors


def main(argv):
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    errors = check(argv[1])
    for e in errors:
        print(f"{argv[1]}: {e}", file=sys.stderr)
    if not errors:
        print(f"{argv[1]}: ok")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
