"""Frames an autopilot could send, written by pymavlink itself, for the
recorder's byte-exactness test.

  rec_autopilot_frames.py OUT_BIN

Writes, concatenated: MAVLink 2 frames signed with a key (HEARTBEAT of an
ArduSub vehicle, SYSTEM_TIME, SCALED_PRESSURE2) and MAVLink 1 frames (the
same messages, ardupilotmega v1.0), several of each with different
sequence numbers and values. Prints one line per frame: "v2s <hex>" or
"v1 <hex>".
"""
import sys
import time

from pymavlink.dialects.v10 import ardupilotmega as v1
from pymavlink.dialects.v20 import ardupilotmega as v2


class Sink:
    def write(self, _b):
        pass


def messages(mod, i):
    return [
        mod.MAVLink_heartbeat_message(mod.MAV_TYPE_SUBMARINE, mod.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                      81, 19, mod.MAV_STATE_ACTIVE, 3),
        mod.MAVLink_system_time_message(1797113734000000 + i * 1000, 1000 * i),
        mod.MAVLink_scaled_pressure2_message(1000 * i, 1013.25 + i, 0.0, 2000 + i),
    ]


def main():
    out = open(sys.argv[1], "wb")
    m2 = v2.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    m2.signing.secret_key = bytes(range(32))
    m2.signing.link_id = 3
    m2.signing.sign_outgoing = True
    m2.signing.timestamp = int((time.time() - 1420070400) * 100000)
    m1 = v1.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    for i in range(5):
        for msg in messages(v2, i):
            b = bytes(msg.pack(m2))
            m2.seq = (m2.seq + 1) % 256
            out.write(b)
            print("v2s", b.hex())
        for msg in messages(v1, i):
            b = bytes(msg.pack(m1))
            m1.seq = (m1.seq + 1) % 256
            out.write(b)
            print("v1", b.hex())


if __name__ == "__main__":
    main()
