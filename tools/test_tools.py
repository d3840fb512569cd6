"""Tests of the stdlib-only tools (run by tools/test.sh: python3 -m unittest discover -s tools)."""
import os
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import check_dialect  # noqa: E402
import compare_trajectories  # noqa: E402


def write(d, name, text):
    p = os.path.join(d, name)
    with open(p, "w") as f:
        f.write(text)
    return p


class CompareTrajectories(unittest.TestCase):
    def test_identical_files_pass_and_offsets_are_measured(self):
        with tempfile.TemporaryDirectory() as d:
            a = write(d, "a.csv", "t_s,x_enu_m,z_enu_m\n0,0,1\n0.02,0.1,1\n0.04,0.2,1\n")
            b = write(d, "b.csv", "t_s,x_enu_m,z_enu_m\n0,0,1.5\n0.04,0.2,1.5\n")
            same = compare_trajectories.compare(a, a)
            self.assertEqual(same["x_enu_m"][0], 0.0)
            r = compare_trajectories.compare(a, b)
            # b is interpolated at 0.02 s: x = 0.1 exactly, z off by 0.5 everywhere.
            self.assertAlmostEqual(r["x_enu_m"][0], 0.0, places=12)
            self.assertAlmostEqual(r["z_enu_m"][0], 0.5, places=12)
            self.assertEqual(compare_trajectories.main([a, a]), 0)
            self.assertEqual(compare_trajectories.main([a, b, "--tol", "0.1"]), 1)
            self.assertEqual(compare_trajectories.main([a, b, "--columns", "x_enu_m"]), 0)

    def test_bad_files_are_reported(self):
        with tempfile.TemporaryDirectory() as d:
            bad = write(d, "bad.csv", "x,y\n1,2\n")
            good = write(d, "g.csv", "t_s,x\n0,1\n")
            with self.assertRaises(SystemExit):
                compare_trajectories.compare(bad, good)


class CheckDialect(unittest.TestCase):
    def test_fieldpilot_dialect_is_clean(self):
        path = os.path.join(HERE, "..", "dialects", "fieldpilot.xml")
        self.assertEqual(check_dialect.check(path), [])

    def test_mistakes_are_caught(self):
        bad = """<mavlink><include>common.xml</include><messages>
        <message id="330" name="FIELDPILOT_X"><description>d</description>
          <field type="float[3]" name="a">a</field><field type="quux" name="b">b</field>
          <field type="uint8_t" name="a">dup</field></message>
        <message id="330" name="lower"><field type="uint8_t" name="c"></field></message>
        </messages></mavlink>"""
        with tempfile.TemporaryDirectory() as d:
            p = write(d, "bad.xml", bad)
            errors = "\n".join(check_dialect.check(p))
        for needle in ["outside fieldpilot's range", "unknown type 'quux'", "repeated field", "used twice", "UPPER_SNAKE", "no description"]:
            self.assertIn(needle, errors)


if __name__ == "__main__":
    unittest.main()
