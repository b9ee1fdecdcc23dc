"""Generate pymavlink bindings for dialects/reckon.xml with pymavlink's own
mavgen, then decode a byte stream (a file of MAVLink 2 frames) and print one
JSON object per message.

usage: mavgen_reckon.py RECKON_XML FRAMES_FILE [SIGNING_KEY_HEX]

With a signing key, MAVLink 2 signatures are verified (pymavlink's own
check) and the summary counts good and bad signatures.
"""
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

try:
    import pymavlink
except ImportError as e:  # the Rust test turns this into a failure
    sys.stderr.write("pymavlink is not installed: %s\n" % e)
    sys.exit(3)


def generate(reckon_xml, out_dir):
    defs = os.path.join(os.path.dirname(pymavlink.__file__), "dialects", "v20")
    xml_dir = os.path.join(out_dir, "xml")
    os.makedirs(xml_dir)
    # reckon.xml includes ardupilotmega.xml: put it beside pymavlink's copies.
    for name in os.listdir(defs):
        if name.endswith(".xml"):
            shutil.copy(os.path.join(defs, name), xml_dir)
    target = os.path.join(xml_dir, "reckon.xml")
    shutil.copy(reckon_xml, target)
    py = os.path.join(out_dir, "reckon.py")
    # Exactly the documented command line of pymavlink's generator.
    r = subprocess.run(
        [sys.executable, "-m", "pymavlink.tools.mavgen", "--lang=Python3",
         "--wire-protocol=2.0", "--output=" + py, target],
        capture_output=True, text=True)
    if r.returncode != 0 or not os.path.exists(py):
        raise SystemExit("mavgen failed:\n" + r.stdout + r.stderr)
    spec = importlib.util.spec_from_file_location("reckon_dialect", py)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def clean(v):
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return None
    if isinstance(v, (bytes, bytearray)):
        return v.decode("ascii", "replace")
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    return v


def main():
    reckon_xml, frames = sys.argv[1], sys.argv[2]
    key = bytes.fromhex(sys.argv[3]) if len(sys.argv) > 3 else None
    with tempfile.TemporaryDirectory() as tmp:
        mod = generate(reckon_xml, tmp)
        m = mod.MAVLink(None)
        m.robust_parsing = True
        if key is not None:
            m.signing.secret_key = key
        data = open(frames, "rb").read()
        bad = 0
        for msg in m.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA":
                bad += 1
                continue
            d = {k: clean(v) for k, v in msg.to_dict().items()}
            d["_id"] = msg.get_msgId()
            d["_sysid"] = msg.get_srcSystem()
            d["_compid"] = msg.get_srcComponent()
            print(json.dumps(d))
        print(json.dumps({
            "mavpackettype": "_SUMMARY",
            "bad": bad,
            "signed": m.signing.sig_count,
            "goodsig": m.signing.goodsig_count,
            "badsig": m.signing.badsig_count,
        }))


if __name__ == "__main__":
    main()
