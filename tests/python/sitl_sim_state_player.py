"""A small "ArduSub SITL" for `reckon sim --live --truth-from` (tests/sim_live.rs).

  sitl_sim_state_player.py TLOG FROM_UNIX_S SECONDS OUT_JSON

Listens on tcp 127.0.0.1 (an ephemeral port, printed as "port N"), accepts
one connection and, like the SITL's TCP port, sends HEARTBEAT (SUBMARINE,
ARDUPILOTMEGA) once a second. SIM_STATE is streamed only after a
COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL for message 108: the SIM_STATE
frames recorded in TLOG (a real ArduSub SITL's, autopilot-view.tlog) from
FROM_UNIX_S for SECONDS, re-timed to real time and sent as recorded.
PARAM_SET is answered with PARAM_VALUE. Writes what it received (commands,
parameter sets with the depth of the last SIM_STATE sent) to OUT_JSON.
"""
import json
import socket
import sys
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as apm


def main():
    tlog, t_from, seconds, out_path = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    states = []
    log = mavutil.mavlink_connection(tlog, dialect="ardupilotmega")
    while True:
        m = log.recv_match(type="SIM_STATE")
        if m is None:
            break
        t = m._timestamp
        if t < t_from:
            continue
        if t > t_from + seconds:
            break
        states.append((t - t_from, m.get_msgbuf(), -m.alt))
    assert len(states) > 8 * seconds, len(states)  # the GCS recorded SIM_STATE at 10 Hz

    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    print("port %d" % srv.getsockname()[1], flush=True)
    srv.settimeout(60)
    conn, _ = srv.accept()
    conn.setblocking(False)

    class W:
        def write(self, b):
            conn.sendall(b)

    mav = apm.MAVLink(W(), srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    got = {"commands": [], "param_sets": [], "heartbeats": 0, "sim_states_sent": 0}
    streaming_since = None
    i = 0
    last_depth = None
    next_hb = 0.0
    start = time.monotonic()
    while True:
        now = time.monotonic()
        if now >= next_hb:
            mav.heartbeat_send(apm.MAV_TYPE_SUBMARINE, apm.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 19, 4)
            next_hb = now + 1.0
        if streaming_since is not None:
            while i < len(states) and now - streaming_since >= states[i][0]:
                conn.sendall(states[i][1])
                last_depth = states[i][2]
                got["sim_states_sent"] += 1
                i += 1
        # After the last SIM_STATE, stay connected until the client leaves
        # (it restores SIM_GPS1_ENABLE on its way out).
        if now - start > seconds + 60:
            break
        try:
            data = conn.recv(65536)
            if not data:
                break
            for m in mav.parse_buffer(data) or []:
                t = m.get_type()
                if t == "HEARTBEAT":
                    got["heartbeats"] += 1
                elif t == "COMMAND_LONG":
                    got["commands"].append({"command": m.command, "param1": m.param1, "param2": m.param2,
                                            "target_system": m.target_system})
                    mav.command_ack_send(m.command, 0)
                    if m.command == apm.MAV_CMD_SET_MESSAGE_INTERVAL and int(m.param1) == 108 \
                            and streaming_since is None:
                        streaming_since = time.monotonic()
                elif t == "PARAM_SET":
                    pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
                    got["param_sets"].append({"param_id": pid.rstrip("\x00"), "value": m.param_value,
                                              "depth_m": last_depth, "after_s": time.monotonic() - start,
                                              "sim_states_sent": got["sim_states_sent"]})
                    mav.param_value_send(pid.rstrip("\x00").encode(), m.param_value, m.param_type, 1, 0)
        except BlockingIOError:
            time.sleep(0.005)
        except ConnectionError:
            break
    with open(out_path, "w") as f:
        json.dump(got, f)
    print("done", flush=True)


if __name__ == "__main__":
    main()
