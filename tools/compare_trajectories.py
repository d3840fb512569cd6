#!/usr/bin/env python3
"""Compares two trajectory CSVs column by column, e.g. `fieldpilot replay-motors` output
against another simulator or a flight log converted to the same columns.

Rows are matched by time: the second file is linearly interpolated at the first file's
times (rows outside its time span are skipped). Prints, per shared column, the largest
absolute difference and the RMS difference; exits 1 if any column's largest difference
exceeds --tol, 0 otherwise. Standard library only.

Usage:
  python3 tools/compare_trajectories.py A.csv B.csv [--columns x_enu_m,z_enu_m] [--tol 1e-3]
"""
import argparse
import csv
import math
import sys


def read(path):
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    if not rows:
        raise SystemExit(f"{path}: empty file")
    header, body = rows[0], rows[1:]
    if "t_s" not in header:
        raise SystemExit(f"{path}: no t_s column")
    try:
        data = [[float(v) for v in r] for r in body]
    except ValueError as e:
        raise SystemExit(f"{path}: {e}")
    return header, data


def interpolate(times, values, t):
    """Linear interpolation of values(times) at t; None outside the span."""
    if not times or t < times[0] or t > times[-1]:
        return None
    lo, hi = 0, len(times) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if times[mid] <= t:
            lo = mid
        else:
            hi = mid
    if times[hi] == times[lo]:
        return values[lo]
    w = (t - times[lo]) / (times[hi] - times[lo])
    return values[lo] + w * (values[hi] - values[lo])


def compare(a_path, b_path, columns=None):
    ha, da = read(a_path)
    hb, db = read(b_path)
    shared = [c for c in ha if c in hb and c != "t_s"]
    if columns:
        missing = [c for c in columns if c not in shared]
        if missing:
            raise SystemExit(f"columns not in both files: {', '.join(missing)}")
        shared = columns
    ta, tb = ha.index("t_s"), hb.index("t_s")
    times_b = [r[tb] for r in db]
    result = {}
    for c in shared:
        ia, ib = ha.index(c), hb.index(c)
        values_b = [r[ib] for r in db]
        diffs = []
        for r in da:
            v = interpolate(times_b, values_b, r[ta])
            if v is not None:
                diffs.append(r[ia] - v)
        if diffs:
            result[c] = (max(abs(d) for d in diffs), math.sqrt(sum(d * d for d in diffs) / len(diffs)), len(diffs))
    return result


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--columns", help="comma-separated subset of columns")
    p.add_argument("--tol", type=float, default=1e-3, help="largest allowed absolute difference")
    args = p.parse_args(argv)
    cols = args.columns.split(",") if args.columns else None
    result = compare(args.a, args.b, cols)
    if not result:
        print("no overlapping rows or columns", file=sys.stderr)
        return 1
    worst = 0.0
    print(f"{'column':<14} {'max |diff|':>14} {'rms':>14} {'rows':>6}")
    for c, (mx, rms, n) in result.items():
        worst = max(worst, mx)
        print(f"{c:<14} {mx:>14.6g} {rms:>14.6g} {n:>6}")
    ok = worst <= args.tol
    print(f"largest difference {worst:.6g} {'<=' if ok else '>'} tolerance {args.tol:g}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
