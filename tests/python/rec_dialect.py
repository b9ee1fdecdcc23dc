"""Shared by reckon's recorder tests: generate pymavlink bindings for
dialects/reckon.xml with pymavlink's own generator (mavgen), from a copy of
the XML placed beside pymavlink's installed dialects/v20/*.xml, and register
them as `pymavlink.dialects.v20.reckon` so that
`mavutil.mavlink_connection(path, dialect="reckon")` uses them.
"""
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile

os.environ["MAVLINK20"] = "1"

try:
    import pymavlink
    import pymavlink.dialects.v20 as v20
except ImportError as e:  # the Rust test turns this into a failure
    sys.stderr.write("pymavlink is not installed: %s\n" % e)
    sys.exit(3)

_TMP = None


def load(reckon_xml):
    """Generate and register the reckon dialect; returns the module."""
    global _TMP
    _TMP = tempfile.mkdtemp(prefix="rec_mavgen_")
    defs = os.path.join(os.path.dirname(pymavlink.__file__), "dialects", "v20")
    xml_dir = os.path.join(_TMP, "v20")
    os.makedirs(xml_dir)
    for name in os.listdir(defs):
        if name.endswith(".xml"):
            shutil.copy(os.path.join(defs, name), xml_dir)
    target = os.path.join(xml_dir, "reckon.xml")
    shutil.copy(reckon_xml, target)
    py = os.path.join(_TMP, "reckon.py")
    r = subprocess.run(
        [sys.executable, "-m", "pymavlink.tools.mavgen", "--lang=Python3",
         "--wire-protocol=2.0", "--output=" + py, target],
        capture_output=True, text=True)
    if r.returncode != 0 or not os.path.exists(py):
        raise SystemExit("mavgen failed:\n" + r.stdout + r.stderr)
    name = "pymavlink.dialects.v20.reckon"
    spec = importlib.util.spec_from_file_location(name, py)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    setattr(v20, "reckon", mod)
    return mod


def cleanup():
    if _TMP:
        shutil.rmtree(_TMP, ignore_errors=True)
