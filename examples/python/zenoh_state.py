import struct
import sys

import zenoh

# StateV2, little-endian, no padding: seq, sim_time_ns, stamp_pub_ns (u64); role, n_joints,
# flags, source (u32); position 3, quaternion 4, velocity 3, omega 3, q 6, qd 6, wrench 6,
# accel 3 (f64); pose_time_ns, pose_seq (u64).
STATE = struct.Struct("<3Q4I3d4d3d3d6d6d6d3d2Q")
assert STATE.size == 328

endpoint, key, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf) as session:
    sub = session.declare_subscriber(key)
    for n, sample in enumerate(sub):
        att = sample.attachment
        if att is None or att.to_bytes() != b"uam_state_v2":
            continue  # another type or version
        payload = sample.payload.to_bytes()
        if len(payload) != STATE.size:
            continue
        v = STATE.unpack(payload)
        seq, sim_time_ns, flags = v[0], v[1], v[5]
        position = v[7:10]
        print(f"seq {seq} t {sim_time_ns * 1e-9:.3f} s flags {flags} position {position}")
        if n + 1 >= count:
            break
