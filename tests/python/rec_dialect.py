"""Shared by reckon's recorder tests: generate pymavlink bindings for
dialects/reckon.xml with pymavlink's own generator (mavgen), from a copy of
the XML placed beside pymavlink's installed dialects/v20/*.xml, and register
them as `pymavlink.dialects.v20.reckon` so that
`mavutil.mavlink_connection(path, dialect="reckon")` uses them.
"""
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mavgen_reckon  # noqa: E402  (the one mavgen wrapper of the tests)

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
    mod = mavgen_reckon.generate(reckon_xml, _TMP)
    name = "pymavlink.dialects.v20.reckon"
    sys.modules[name] = mod
    setattr(v20, "reckon", mod)
    return mod


def cleanup():
    if _TMP:
        shutil.rmtree(_TMP, ignore_errors=True)
