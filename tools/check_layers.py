#!/usr/bin/env python3
"""The library's import graph, checked (issue #12): no module imports one of its own layer or
above, no two files of one module import each other in a loop, and no source file is much
over 800 lines. (A file may use the items of its own module's mod.rs, Rust's usual shape.)

Layers, lowest first (a module may use only modules of lower layers and itself):

    0  math, rng, error, cpu         units and Eq. (1)/(2)/(12), seeded randomness, errors,
                                     the run-time CPU check of the vector kernels
    1  frames, wind, wire            ENU/FLU <-> NED/FRD, the only place; the Dryden gusts;
                                     MAVLink types + codec
    2  vehicle, world, nn, mission   the airframe, the world, the networks; mission items,
                                     geodesy, plan files (on wire's MAVLink types)
    3  sensors, estimate             ideal proximity, the scan, clustering; the state estimate
    4  control                       SE(3), the DRL cascade, the APF
    5  sim                           stepping and trials
    6  train, eval                   TD3 and the environments (the avoidance task flies a sim
                                     trial); the paper's experiments, A*, plots
    7  sitl, bridge                  the simulated autopilot; the companion computer
    8  link                          the socket shells and fly's orchestration

Test code (`#[cfg(test)]` blocks and tests.rs files) may use anything. Run from the
repository root: `python3 tools/check_layers.py`; exits 1 with the offending imports.
"""
import os
import re
import sys

LAYERS = {
    "math": 0, "rng": 0, "error": 0, "cpu": 0,
    "frames": 1, "wind": 1, "wire": 1,
    "vehicle": 2, "world": 2, "nn": 2, "mission": 2,
    "sensors": 3, "estimate": 3,
    "control": 4,
    "sim": 5,
    "train": 6, "eval": 6,
    "sitl": 7, "bridge": 7,
    "link": 8,
}
MAX_LINES = 800
SRC = "src"


def strip(text):
    """Source without comments, string literals and test blocks."""
    k = text.find("#[cfg(test)]")
    if k >= 0:
        text = text[:k]
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r"//[^\n]*", "", text)
    text = re.sub(r'"(?:\\.|[^"\\])*"', '""', text)
    return text


def expand(prefix, body):
    """`a::{b, c::{d, e}}` -> [a::b, a::c::d, a::c::e]."""
    out, depth, cur = [], 0, ""
    parts = []
    for ch in body:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    for p in parts:
        p = p.strip()
        if not p:
            continue
        m = re.match(r"^([\w:]*?)(?:::)?\{(.*)\}$", p, flags=re.S)
        if m:
            out += expand(prefix + ([m.group(1)] if m.group(1) else []), m.group(2))
        else:
            out.append("::".join(prefix + [p.split(" as ")[0].strip()]))
    return out


def paths(text):
    """Every `crate::…` and `super::…` path the code names."""
    found = []
    for m in re.finditer(r"\buse\s+([^;]+);", text):
        found += [p for p in expand([], m.group(1)) if p.startswith(("crate::", "super::"))]
    found += re.findall(r"\b(?:crate|super)(?:::\w+)+", text)
    return found


def module_of(path):
    """src/a/b.rs -> ['a', 'b']; src/a/mod.rs -> ['a']; src/x.rs -> ['x']."""
    rel = os.path.relpath(path, SRC)[:-3].split(os.sep)
    return rel[:-1] if rel[-1] == "mod" else rel


def main():
    problems = []
    files = []
    for root, _, names in os.walk(SRC):
        for n in names:
            if n.endswith(".rs"):
                files.append(os.path.join(root, n))
    siblings = {}  # directory -> {file module: set(sibling modules it uses)}
    for f in sorted(files):
        text = open(f, encoding="utf-8").read()
        lines = text.count("\n")
        if lines > MAX_LINES * 1.05:
            problems.append(f"{f}: {lines} lines (over ~{MAX_LINES})")
        mod = module_of(f)
        if mod[0] in ("main", "lib", "cli") or os.path.basename(f) == "tests.rs":
            continue
        top = mod[0]
        is_facade = f.endswith("mod.rs") or len(mod) == 1
        for p in paths(strip(text)):
            segs = p.split("::")
            if segs[0] == "crate":
                target = segs[1]
                if target not in LAYERS:
                    continue
                if target != top and LAYERS[target] >= LAYERS.get(top, 99):
                    problems.append(f"{f}: uses crate::{target} (layer {LAYERS[target]}) from {top} (layer {LAYERS[top]})")
                if target == top and len(mod) > 1 and len(segs) > 2:
                    siblings.setdefault(top, {}).setdefault(mod[1], set()).add(segs[2])
            elif segs[0] == "super" and not is_facade and len(mod) >= 2:
                parent_dir = os.path.dirname(f)
                name = segs[1] if len(segs) > 1 else ""
                if os.path.exists(os.path.join(parent_dir, name + ".rs")) or os.path.isdir(os.path.join(parent_dir, name)):
                    siblings.setdefault("/".join(mod[:-1]), {}).setdefault(mod[-1], set()).add(name)
    # Cycles among sibling files.
    for d, graph in siblings.items():
        for start in graph:
            stack, seen = [(start, [start])], set()
            while stack:
                node, trail = stack.pop()
                for nxt in graph.get(node, ()):
                    if nxt == start:
                        problems.append(f"src/{d}: import loop {' -> '.join(trail + [nxt])}")
                    elif nxt not in seen and nxt != node:
                        seen.add(nxt)
                        stack.append((nxt, trail + [nxt]))
    if problems:
        print("\n".join(sorted(set(problems))), file=sys.stderr)
        return 1
    print(f"layers: ok ({len(files)} files)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
