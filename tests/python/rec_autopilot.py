"""A pymavlink "autopilot" for reckon's live interop test (ArduSub-like).

  rec_autopilot.py RECKON_XML PORT DURATION_S OUT_JSON

Listens on udpin:127.0.0.1:PORT (reckon runs with udpout:127.0.0.1:PORT),
answers reckon's stream requests, and streams HEARTBEAT, SYSTEM_TIME (1 Hz),
GPS_RAW_INT and SCALED_PRESSURE2 (5 Hz) of a vehicle that is surfaced for
12 s, dives to 3 m for 20 s and surfaces again, moving at 1.5 m/s on a
course of 30°. Writes what it received from reckon as JSON.
"""
import json
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rec_dialect  # noqa: E402

SPEED, COURSE = 1.5, math.radians(30.0)
LAT0, LON0, R = 47.0, -3.0, 6378137.0
SURF1, DIVE = 12.0, 20.0


def depth(t):
    if t < SURF1 or t >= SURF1 + DIVE:
        return 0.0
    d = t - SURF1
    return max(0.0, min(3.0, d / 2.0, (DIVE - d) / 2.0))


def main():
    xml, port, duration, out_path = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    mod = rec_dialect.load(xml)
    from pymavlink import mavutil
    # Port 0: the kernel picks a free one, said on the "listening" line (a
    # port picked by the test and bound here later can be taken meanwhile).
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:%d" % port, dialect="reckon",
                                      source_system=1, source_component=1)
    port = conn.port.getsockname()[1]
    print("listening %d" % port, flush=True)  # the test starts reckon on this line
    got = {}
    reckon_ids = set()
    first = {}
    t0 = time.monotonic()
    next_tick = t0
    i = 0
    peer = False
    while time.monotonic() - t0 < duration:
        while True:
            m = conn.recv_match(blocking=False)
            if m is None:
                break
            t = m.get_type()
            if t == "BAD_DATA":
                got["BAD_DATA"] = got.get("BAD_DATA", 0) + 1
                continue
            peer = True
            got[t] = got.get(t, 0) + 1
            reckon_ids.add((m.get_srcSystem(), m.get_srcComponent()))
            if t not in first:
                first[t] = {k: (None if isinstance(v, float) and math.isnan(v) else v)
                            for k, v in m.to_dict().items() if not isinstance(v, (bytes, bytearray))}
            if t == "COMMAND_LONG":
                conn.mav.command_ack_send(m.command, 0)
        now = time.monotonic()
        if now < next_tick:
            time.sleep(min(0.005, next_tick - now))
            continue
        next_tick += 0.2
        if not peer:
            continue
        t = now - t0
        if i % 5 == 0:
            conn.mav.heartbeat_send(mod.MAV_TYPE_SUBMARINE, mod.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, mod.MAV_STATE_ACTIVE)
            conn.mav.system_time_send(int(time.time() * 1e6), int(t * 1000))
        n = SPEED * math.cos(COURSE) * t
        e = SPEED * math.sin(COURSE) * t
        lat = LAT0 + math.degrees(n / R)
        lon = LON0 + math.degrees(e / (R * math.cos(math.radians(LAT0))))
        d = depth(t)
        surfaced = d < 0.05
        conn.mav.scaled_pressure2_send(int(t * 1000), 1013.25 + d * 1025 * 9.80665 / 100, 0.0, 1500)
        conn.mav.gps_raw_int_send(int(t * 1e6), 3 if surfaced else 0, int(round(lat * 1e7)), int(round(lon * 1e7)), 0,
                                  80 if surfaced else 9999, 120, 65535, 65535, 14 if surfaced else 0,
                                  h_acc=800 if surfaced else 0)
        i += 1
    with open(out_path, "w") as f:
        json.dump({"received": got, "senders": sorted(reckon_ids), "first": first}, f)
    rec_dialect.cleanup()


if __name__ == "__main__":
    main()
