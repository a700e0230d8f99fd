"""The uam message contract for Python controllers, on the iceoryx2 Python bindings.

Mirrors the Rust crates: uam_msg (common/msg: the `#[repr(C)]` payloads `uam_state_v2` and
`uam_command_v1`, their flags and the receiver's validation) and uam_node (common/node:
service names, the instance's iceoryx2 file prefix `uam_<instance>_`, and the one service
builder every process uses: history 0, subscriber buffer 1, safe overflow, 4 publishers,
4 subscribers, 8 nodes; the stats file).
A service opened with a different payload layout, type name or quality of service is refused
by iceoryx2, so a mismatch here fails at start-up, never as misread numbers.

Pinned to the iceoryx2 version of the Rust workspace: `pip install iceoryx2==0.10.0`.
"""

import ctypes
import os
import time

import iceoryx2 as iox2

ICEORYX2_VERSION = "0.10.0"

# Largest arm the fixed-size types carry (uam_msg::MAX_JOINTS).
MAX_JOINTS = 6

ROLE_LEADER = 0
ROLE_FOLLOWER = 1
ROLE_NAMES = {ROLE_LEADER: "leader", ROLE_FOLLOWER: "follower"}

# StateV2.flags
STATE_FAILSAFE = 1
STATE_HARDWARE = 2
STATE_LAST = 4
# StateV2.source
SOURCE_TRUTH = 0
SOURCE_SENSORS = 1
SOURCE_VEHICLE_ESTIMATE = 2
# CommandV1.flags
COMMAND_HOLD = 1
COMMAND_SATURATED = 2

# uam_node::transport: room for the real port plus rogue-publisher tests.
MAX_PUBLISHERS = 4
MAX_SUBSCRIBERS = 4
MAX_NODES = 8
MAX_INSTANCE_LEN = 48

F64x3 = ctypes.c_double * 3
F64x4 = ctypes.c_double * 4
F64x6 = ctypes.c_double * 6
F64xJ = ctypes.c_double * MAX_JOINTS


class StateV2(ctypes.Structure):
    """Plant to controller, once per control period: service uam/<instance>/<role>/state."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("sim_time_ns", ctypes.c_uint64),
        ("stamp_pub_ns", ctypes.c_uint64),
        ("role", ctypes.c_uint32),
        ("n_joints", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("source", ctypes.c_uint32),  # 0 true state, 1 raw sensors, 2 the vehicle's estimate
        ("position", F64x3),
        ("quaternion", F64x4),  # body to world, (w, x, y, z)
        ("velocity", F64x3),  # world
        ("omega", F64x3),  # body
        ("q", F64xJ),
        ("qd", F64xJ),
        ("wrench", F64x6),  # on the gripper, world: force N, torque N m
        ("accel", F64x3),  # specific force, body, m/s^2 (accelerometer)
        ("pose_time_ns", ctypes.c_uint64),  # when position/quaternion were measured
        ("pose_seq", ctypes.c_uint64),  # motion-capture samples so far
    ]

    @staticmethod
    def type_name():
        return "uam_state_v2"


class CommandV1(ctypes.Structure):
    """Controller to plant, answering one state: service uam/<instance>/<role>/command."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("state_seq", ctypes.c_uint64),
        ("stamp_state_pub_ns", ctypes.c_uint64),
        ("stamp_state_recv_ns", ctypes.c_uint64),
        ("stamp_pub_ns", ctypes.c_uint64),
        ("role", ctypes.c_uint32),
        ("n_joints", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("u", F64x4),  # U1 thrust N, U2, U3 (N on the arm length), U4 N m: eq. (24)
        ("tau", F64xJ),  # joint torques, N m
        ("ref_position", F64x3),  # logged by the plant, not used for actuation
        ("ref_yaw", ctypes.c_double),
    ]

    @staticmethod
    def type_name():
        return "uam_command_v1"


# The Rust sizes; a platform that packed differently would fail here, not on the wire.
assert ctypes.sizeof(StateV2) == 328 and ctypes.alignment(StateV2) == 8
assert ctypes.sizeof(CommandV1) == 168 and ctypes.alignment(CommandV1) == 8

# uam_msg::limits: what a receiver accepts.
POSITION_M = 1.0e4
VELOCITY_M_S = 1.0e3
OMEGA_RAD_S = 1.0e3
JOINT_RAD = 1.0e3
WRENCH = 1.0e5
ACCEL_M_S2 = 1.0e4


def _all_below(values, bound):
    for v in values:
        if v != v or v in (float("inf"), float("-inf")):
            return "non_finite"
        if abs(v) > bound:
            return "magnitude"
    return None


def validate_state(s, role, n_joints, last_seq):
    """uam_msg::StateV2::validate: None if acceptable, else the reason (a counter name)."""
    if s.role != role or s.n_joints != n_joints:
        return "header"
    if last_seq is not None and s.seq <= last_seq:
        return "sequence"
    for values, bound in (
        (s.position, POSITION_M),
        (s.velocity, VELOCITY_M_S),
        (s.omega, OMEGA_RAD_S),
        (s.q, JOINT_RAD),
        (s.qd, OMEGA_RAD_S),
        (s.wrench, WRENCH),
        (s.accel, ACCEL_M_S2),
    ):
        r = _all_below(values, bound)
        if r:
            return r
    if s.source > SOURCE_VEHICLE_ESTIMATE or s.pose_time_ns > s.sim_time_ns:
        return "header"
    r = _all_below(s.quaternion, 1.0 + 1e-6)
    if r:
        return r
    n2 = sum(c * c for c in s.quaternion)
    if abs(n2 - 1.0) > 1e-6:
        return "magnitude"
    return None


def now_ns():
    """CLOCK_MONOTONIC, the clock of every stamp."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def check_instance(instance):
    ok = all(c.isascii() and (c.isalnum() or c in "_-") for c in instance)
    if not instance or len(instance) > MAX_INSTANCE_LEN or not ok:
        raise ValueError(
            f"instance name `{instance}`: 1 to {MAX_INSTANCE_LEN} letters, digits, `_` or `-`"
        )


def service_name(instance, role, topic):
    """uam/<instance>/<role>/<topic>, topic `state` or `command`."""
    return f"uam/{instance}/{ROLE_NAMES[role]}/{topic}"


def config(instance):
    """The instance's iceoryx2 config: its own file prefix, as uam_node::config builds it, under
    the user's root the launcher names in UAM_IPC_ROOT (iceoryx2's default root otherwise)."""
    check_instance(instance)
    c = iox2.config.default()
    root = os.environ.get("UAM_IPC_ROOT")
    if root:
        c.global_cfg.root_path = iox2.Path.new(root if root.endswith("/") else root + "/")
    c.global_cfg.prefix = iox2.FileName.new(f"uam_{instance}_")
    return c


def node(instance, name):
    """A node of this instance (signal handling is the caller's), after removing what dead
    nodes of crashed runs left behind; its files made owner-only as uam_node::node does."""
    cfg = config(instance)
    n = (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(name))
        .config(cfg)
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    n.try_cleanup_dead_nodes()
    _owner_only(instance, cfg, n)
    return n


def _owner_only(instance, cfg, n):
    # iceoryx2 0.10 leaves the instance's node counter in /dev/shm at 0666 and the node's
    # directory at 0750 (uam_node::shm says why); take group and other access off.
    prefix = f"uam_{instance}_"
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        names = []
    for f in names:
        rest = f[len(prefix):] if f.startswith(prefix) else None
        if (
            rest
            and len(rest) > 40
            and all(c in "0123456789abcdefABCDEF" for c in rest[:40])
            and rest[40:].startswith("_node")
            and rest.endswith(".global_mgmt")
        ):
            _narrow(os.path.join("/dev/shm", f), 0o600)
    node_dir = _path_str(cfg.global_cfg.node_dir)
    _narrow(os.path.join(node_dir, str(n.id.value)), 0o700)


def _path_str(p):
    # iceoryx2's Path prints as `Path { value: StaticString<255> { len: N, data: "..." } }`.
    s = str(p)
    return s.split('data: "', 1)[1].rsplit('"', 1)[0] if 'data: "' in s else s


def _narrow(path, mode):
    try:
        if os.stat(path).st_mode & 0o077:
            os.chmod(path, mode)
    except FileNotFoundError:
        pass


def pubsub(n, name, payload):
    """The one builder of every data service (uam_node::pubsub): latest value."""
    return (
        n.service_builder(iox2.ServiceName.new(name))
        .publish_subscribe(payload)
        .history_size(0)
        .subscriber_max_buffer_size(1)
        .subscriber_max_borrowed_samples(1)
        .enable_safe_overflow(True)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )


def event_service(n, name):
    """Wake-up events of `--strategy event`: same name as the data service (uam_node::transport)."""
    return (
        n.service_builder(iox2.ServiceName.new(name))
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )


class Rx:
    """Receiving end: the newest waiting sample, copied out."""

    def __init__(self, n, name, payload):
        self.name = name
        self.payload = payload
        self.service = pubsub(n, name, payload)
        self.subscriber = self.service.subscriber_builder().buffer_size(1).create()

    def drain(self):
        """Every waiting sample, oldest first, as copies (non-blocking)."""
        out = []
        while True:
            sample = self.subscriber.receive()
            if sample is None:
                return out
            out.append(self.payload.from_buffer_copy(sample.payload().contents))
            sample.delete()


class Tx:
    """Sending end: copies a payload into a loaned sample and delivers it; with `notify`,
    also wakes the same-named event service's listeners."""

    def __init__(self, n, name, payload, notify=False):
        self.name = name
        self.service = pubsub(n, name, payload)
        self.publisher = self.service.publisher_builder().create()
        self.notifier = event_service(n, name).notifier_builder().create() if notify else None

    def send(self, value):
        sample = self.publisher.loan_uninit()
        sample = sample.write_payload(value)
        sample.send()
        if self.notifier is not None:
            self.notifier.notify()


# ---- The stats file every process writes at exit (uam_node::ProcessStats, uam_rt::LatencyStats) ----
# Histograms are HdrHistogram V2 encodings with the bounds of uam_rt (1 ns .. 10 s, 3
# significant digits), so `uam run` merges a Python controller's numbers into the deadline
# report exactly like a Rust one's.

HIST_LOW_NS = 1
HIST_HIGH_NS = 10_000_000_000
HIST_SIGFIG = 3
METRICS = ("lateness", "compute", "ipc_state", "ipc_command", "sensor_to_actuation")

_SUB_BUCKET_COUNT_MAGNITUDE = 11  # ceil(log2(2 * 10^3))
_SUB_BUCKET_HALF_MAGNITUDE = 10
_SUB_BUCKET_HALF_COUNT = 1 << _SUB_BUCKET_HALF_MAGNITUDE
_SUB_BUCKET_MASK = (1 << _SUB_BUCKET_COUNT_MAGNITUDE) - 1
_LEADING_ZERO_BASE = 64 - _SUB_BUCKET_COUNT_MAGNITUDE


class Histogram:
    """The counts array of an hdrhistogram with uam_rt's bounds (saturating record)."""

    def __init__(self):
        self.counts = {}
        self.max_index = 0

    @staticmethod
    def index_for(value):
        v = min(max(int(value), 0), HIST_HIGH_NS)
        leading_zeros = 64 - (v | _SUB_BUCKET_MASK).bit_length()
        bucket = _LEADING_ZERO_BASE - leading_zeros
        sub = v >> bucket
        return ((bucket + 1) << _SUB_BUCKET_HALF_MAGNITUDE) + sub - _SUB_BUCKET_HALF_COUNT

    def record(self, value):
        i = self.index_for(value)
        self.counts[i] = self.counts.get(i, 0) + 1
        self.max_index = max(self.max_index, i)

    def v2(self):
        """HdrHistogram V2 (uncompressed): 40-byte header, zig-zag LEB128 counts with zero runs
        as negative lengths, up to the highest recorded index."""
        body = bytearray()
        i = 0
        while i <= self.max_index:
            c = self.counts.get(i, 0)
            i += 1
            if c == 0:
                run = 1
                while i <= self.max_index and self.counts.get(i, 0) == 0:
                    run += 1
                    i += 1
                value = -run if run > 1 else 0
            else:
                value = c
            zz = (value << 1) ^ (value >> 63)
            while True:
                byte = zz & 0x7F
                zz >>= 7
                if zz:
                    body.append(byte | 0x80)
                else:
                    body.append(byte)
                    break
        import struct

        head = struct.pack(
            ">IIIIQQd",
            0x1C849303 | 0x10,
            len(body),
            0,
            HIST_SIGFIG,
            HIST_LOW_NS,
            HIST_HIGH_NS,
            1.0,
        )
        return head + bytes(body)


class LatencyStats:
    """uam_rt::LatencyStats: histograms, loop counters and late events of one process."""

    def __init__(self, process, period_ns, cpu=None):
        self.process = process
        self.period_ns = period_ns
        self.late_threshold_ns = period_ns // 4
        self.cpu = cpu
        self.hist = {m: Histogram() for m in METRICS}
        self.counters = dict(
            cycles=0,
            overruns=0,
            skipped_cycles=0,
            early_wakes=0,
            deadline_checks=0,
            deadline_misses=0,
            events_dropped=0,
            event_timeouts=0,
        )
        self.events = []

    def _event(self, kind, t_ns, value_ns):
        # A late interval touching the previous one of its kind extends it (uam_rt push_event).
        start = t_ns - value_ns
        if self.events and self.events[-1]["kind"] == kind and start <= self.events[-1]["t_ns"]:
            last = self.events[-1]
            first = min(start, last["t_ns"] - last["value_ns"])
            last["t_ns"] = max(last["t_ns"], t_ns)
            last["value_ns"] = last["t_ns"] - first
            return
        if len(self.events) >= 1 << 18:
            self.counters["events_dropped"] += 1
            return
        self.events.append(dict(kind=kind, t_ns=t_ns, value_ns=value_ns))

    def record_span(self, metric, from_ns, to_ns):
        self.hist[metric].record(max(to_ns - from_ns, 0))

    def record_tick(self, deadline_ns, woke_ns, skipped, overrun):
        self.counters["cycles"] += 1
        self.counters["skipped_cycles"] += skipped
        self.counters["overruns"] += int(overrun)
        late = woke_ns - deadline_ns
        if late < 0:
            self.counters["early_wakes"] += 1
        late = max(late, 0)
        self.hist["lateness"].record(late)
        if late > self.late_threshold_ns:
            self._event("late_wake", woke_ns, late)

    def record_compute(self, start_ns, end_ns):
        d = max(end_ns - start_ns, 0)
        self.hist["compute"].record(d)
        if d > self.late_threshold_ns:
            self._event("long_compute", end_ns, d)

    def to_json(self):
        return dict(
            format="uam-latency-stats-v1",
            process=self.process,
            cpu=self.cpu,
            period_ns=self.period_ns,
            late_threshold_ns=self.late_threshold_ns,
            counters=self.counters,
            events=self.events,
            histograms=[dict(metric=m, v2_hex=self.hist[m].v2().hex()) for m in METRICS],
        )


def io_counters():
    """uam_node::IoCounters, all zero."""
    return dict(
        received=0,
        rejected_non_finite=0,
        rejected_magnitude=0,
        rejected_sequence=0,
        rejected_header=0,
        late_answers=0,
        sent=0,
        stale_periods=0,
        holds=0,
        stale_entries=0,
        rows_dropped=0,
    )


def write_stats(path, process, mode, end, counters, knobs, latency):
    """The `--stats FILE` of uam_node::write_stats. `end` is "completed", "stopped" or an error
    text (written as {"failed": text})."""
    import json

    e = end if end in ("completed", "stopped") else {"failed": end}
    doc = dict(
        process=process,
        mode=mode,
        end=e,
        counters=counters,
        knobs=knobs,
        latency=latency.to_json(),
    )
    with open(path, "w") as f:
        json.dump(doc, f, indent=2)
