"""fieldpilot's MAVLink dialect for pymavlink: generates a Python module from
dialects/fieldpilot.xml with mavgen (next to pymavlink's own copies of the upstream
common/standard/minimal XML, which the dialect includes; nothing upstream is copied into
the repository) and imports it.

    import fpdialect
    fp = fpdialect.load()              # cached under target/pymavlink-dialect/
    mav = fp.MAVLink(None, srcSystem=245, srcComponent=191)
    frame = fp.MAVLink_fieldpilot_motor_setpoint_message(...).pack(mav)
"""
import importlib.util
import os
import shutil
import subprocess
import sys

import pymavlink

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
XML = os.path.join(ROOT, "dialects", "fieldpilot.xml")


def load(out_dir=None):
    """Generates (if stale) and imports the fieldpilot dialect module."""
    out_dir = out_dir or os.path.join(ROOT, "target", "pymavlink-dialect")
    os.makedirs(out_dir, exist_ok=True)
    py = os.path.join(out_dir, "fieldpilot.py")
    if not os.path.exists(py) or os.path.getmtime(py) < os.path.getmtime(XML):
        upstream = os.path.join(os.path.dirname(pymavlink.__file__), "dialects", "v20")
        for name in ("common.xml", "standard.xml", "minimal.xml"):
            shutil.copy(os.path.join(upstream, name), out_dir)
        shutil.copy(XML, out_dir)
        subprocess.run([sys.executable, "-m", "pymavlink.tools.mavgen", "--lang=Python3", "--wire-protocol=2.0",
                        f"--output={py}", os.path.join(out_dir, "fieldpilot.xml")], check=True,
                       stdout=subprocess.DEVNULL)
    spec = importlib.util.spec_from_file_location("fieldpilot_dialect", py)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
