"""pymavlink side of reckon's recorder tests.

  rec_tlog.py read  RECKON_XML TLOG   read a tlog with mavutil (dialect
                                      "reckon"), print a JSON summary
  rec_tlog.py write RECKON_XML TLOG [SECONDS]
                                      write a MAVProxy-style tlog: an ArduSub
                                      autopilot, reckon's raw DVL/heading
                                      messages and unrelated traffic from
                                      other systems; print a JSON summary.
                                      SECONDS (default 360: one dive) repeats
                                      the 300 s surface + dive cycle (the
                                      replay bench's long survey)
"""
import json
import math
import os
import struct
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rec_dialect  # noqa: E402


def read(xml, path):
    rec_dialect.load(xml)
    from pymavlink import mavutil
    mlog = mavutil.mavlink_connection(path, dialect="reckon", robust_parsing=True)
    counts = {}
    bad = 0
    first_dvl = None
    first_t = last_t = None
    sources = {}
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        t = m.get_type()
        if t == "BAD_DATA":
            bad += 1
            continue
        counts[t] = counts.get(t, 0) + 1
        sources.setdefault(t, set()).add((m.get_srcSystem(), m.get_srcComponent()))
        ts = getattr(m, "_timestamp", None)
        if ts is not None:
            first_t = ts if first_t is None else first_t
            last_t = ts
        if t == "RECKON_DVL_RAW" and first_dvl is None:
            first_dvl = {"time_usec": m.time_usec, "vx": m.vx, "vy": m.vy, "vz": m.vz,
                         "fom": None if math.isnan(m.fom) else m.fom, "valid": m.valid}
    print(json.dumps({"counts": counts, "bad": bad, "first_dvl": first_dvl,
                      "first_timestamp": first_t, "last_timestamp": last_t,
                      "sources": {k: sorted(v) for k, v in sources.items()}}))
    rec_dialect.cleanup()


def write(xml, path, seconds=None):
    mod = rec_dialect.load(xml)
    out = open(path, "wb")
    links = {}

    def link(sysid, compid):
        k = (sysid, compid)
        if k not in links:
            links[k] = mod.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        return links[k]

    counts = {"dvl": 0, "heading": 0, "gps_ours": 0, "gps_other": 0, "unknown": 0}
    T0 = 1_797_200_000_000_000          # MAVProxy's clock (Unix µs)
    H0 = 123_456_789                    # reckon's host clock at t = 0 (µs)

    def put(t_us, msg, sysid, compid, delay_us=500):
        buf = msg.pack(link(sysid, compid))
        out.write(struct.pack(">Q", T0 + t_us + delay_us) + buf)

    speed, course, k_true, beta = 1.5, math.radians(30.0), 1.03, math.radians(2.0)
    lat0, lon0 = 47.0, -3.0
    R = 6378137.0
    surf, dive = 60.0, 240.0
    end = float(seconds) if seconds else surf + dive + surf

    def depth(t):
        t = t % (surf + dive)
        if t < surf:
            return 0.0
        d = t - surf
        return max(0.0, min(10.0, d / 2.0, (dive - d) / 2.0))

    step = 0.02  # 50 Hz base tick
    i = 0
    while i * step < end:
        t = i * step
        tu = int(round(t * 1e6))
        if i % 50 == 0:   # 1 Hz
            put(tu, mod.MAVLink_heartbeat_message(mod.MAV_TYPE_SUBMARINE, mod.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, mod.MAV_STATE_ACTIVE, 3), 1, 1)
            put(tu, mod.MAVLink_system_time_message(T0 + tu, int(t * 1000)), 1, 1)
            # Unrelated traffic: a GCS, another vehicle, a camera.
            put(tu + 300, mod.MAVLink_heartbeat_message(mod.MAV_TYPE_GCS, mod.MAV_AUTOPILOT_INVALID, 0, 0, mod.MAV_STATE_ACTIVE, 3), 255, 190)
            put(tu + 310, mod.MAVLink_heartbeat_message(mod.MAV_TYPE_SUBMARINE, mod.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, mod.MAV_STATE_ACTIVE, 3), 2, 1)
            put(tu + 320, mod.MAVLink_gps_raw_int_message(tu, 3, -330000000, 1510000000, 0, 70, 100, 0, 0, 12), 2, 1)
            counts["gps_other"] += 1
            put(tu + 330, mod.MAVLink_attitude_message(int(t * 1000), 0.1, 0.2, 1.0, 0, 0, 0), 3, 100)
            # A frame of a dialect neither side knows (message id 60050).
            payload = bytes([1, 2, 3, 4])
            hdr = bytes([0xFD, len(payload), 0, 0, i % 256, 4, 25, 0x92, 0xEA, 0x00])
            out.write(struct.pack(">Q", T0 + tu + 340) + hdr + payload + b"\x12\x34")
            counts["unknown"] += 1
        if i % 10 == 0:   # 5 Hz autopilot streams and DVL
            n = speed * math.cos(course) * t
            e = speed * math.sin(course) * t
            lat = lat0 + math.degrees(n / R)
            lon = lon0 + math.degrees(e / (R * math.cos(math.radians(lat0))))
            d = depth(t)
            surfaced = d < 0.05
            put(tu, mod.MAVLink_scaled_pressure2_message(int(t * 1000), 1013.25 + d * 1025 * 9.80665 / 100, 0.0, 1500), 1, 1)
            put(tu, mod.MAVLink_gps_raw_int_message(
                tu, 3 if surfaced else 0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0,
                80 if surfaced else 9999, 120, 65535, 65535,
                14 if surfaced else 0, h_acc=800 if surfaced else 0), 1, 1)
            counts["gps_ours"] += 1
            v = speed / k_true
            td = tu + 37000
            put(td, mod.MAVLink_reckon_dvl_raw_message(H0 + td, v * math.cos(beta), -v * math.sin(beta), 0.0, 0.003, 20.0 - d, 1), 1, 191, delay_us=800 + (i * 37) % 1500)
            counts["dvl"] += 1
        if i % 5 == 0:    # 10 Hz heading
            th = tu + 13000
            put(th, mod.MAVLink_reckon_heading_raw_message(H0 + th, math.degrees(course), 0.5, -1.0, 1), 1, 191, delay_us=600 + (i * 53) % 1200)
            counts["heading"] += 1
        i += 1
    out.close()
    print(json.dumps(counts))
    rec_dialect.cleanup()


if __name__ == "__main__":
    cmd, xml, path = sys.argv[1], sys.argv[2], sys.argv[3]
    {"read": read, "write": write}[cmd](xml, path, *sys.argv[4:])
