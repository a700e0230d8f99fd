#!/usr/bin/env python3
"""A follower controller in Python, run by `uam run --follower-cmd "python3 examples/python/follower.py"`.

It is a complete follower on the iceoryx2 Python bindings, in place of `uam-follower`, with
the same command line and the same duties:

- it opens only the follower's own two services (`uam/<instance>/follower/state` and
  `.../command`): like the built-in follower it learns nothing of the leader's;
- it answers every state it accepts with one command (`state_seq`, an increasing `seq`, the
  stamps), in lockstep (the plant waits for it) and in realtime (its own absolute-deadline
  loop at the plant's rate, half a period after the plant's tick, holding when the state is
  stale);
- it writes the same stats file, so the launcher's deadline report shows its compute time.

The law (standard library only, no numpy):
1. admittance on its own gripper wrench: the wrench is tared at the first state (the pair
   hovers, the follower carries its share of the beam), low-passed, and the tared force moves
   a position reference, v_d = beta F (the paper's eq. 21 on x, y, z; along x the beam's
   pull shows as pitch torque at the gripper, so that torque counts as force too); the tared
   yaw torque turns the yaw reference;
2. a position/attitude controller for the UAV: Lee's SE(3) law (geometric tracking, paper
   ref. [41]) on that reference, the tared load share fed forward in thrust;
3. the arm: a joint PD (gains per unit inertia times the joint's inertia) with gravity
   compensation of the links and the tared gripper load, the first joint turned against the
   UAV's roll so the arm stays vertical.

Every gain comes from the run's parameter file (`control.*`), like the Rust follower's.
"""

import argparse
import ctypes
import math
import os
import signal
import sys
import time
import tomllib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import uam_msg as um  # noqa: E402

G = 9.81


# ---------- small 3-vector / 3x3 algebra on tuples and lists ----------
def add(a, b):
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def scale(a, s):
    return [a[0] * s, a[1] * s, a[2] * s]


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def norm(a):
    return math.sqrt(dot(a, a))


def mat_vec(m, v):
    return [dot(m[0], v), dot(m[1], v), dot(m[2], v)]


def mat_t_vec(m, v):
    return [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def transpose(m):
    return [[m[j][i] for j in range(3)] for i in range(3)]


def quat_to_matrix(w, x, y, z):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def axis_angle(axis, angle):
    """Rodrigues: rotation by `angle` about the unit `axis`."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    t = 1 - c
    return [
        [c + x * x * t, x * y * t - z * s, x * z * t + y * s],
        [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
        [z * x * t - y * s, z * y * t + x * s, c + z * z * t],
    ]


def rot_z(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]


# ---------- the arm's kinematics from the parameter file ----------
class Arm:
    """Serial arm on the UAV body (config.rs ArmParams): joint frames, link centres of mass,
    gripper point, gravity torques and each joint's inertia about its own axis."""

    def __init__(self, p):
        self.links = []
        for link in p["arm"]["links"]:
            a = link["joint_axis"]
            n = norm(a)
            self.links.append(
                dict(
                    offset=list(link["joint_offset"]),
                    axis=[a[0] / n, a[1] / n, a[2] / n],
                    mass=link["mass"],
                    com=list(link["com"]),
                    inertia=list(link["inertia"]),
                )
            )
        self.tool = list(p["arm"]["tool"])
        self.n = len(self.links)
        self.mass = sum(link["mass"] for link in self.links)

    def frames(self, position, r_body, q):
        """World joint origins, joint axes, link rotations and centres of mass, gripper point."""
        origins, axes, rots, coms = [], [], [], []
        o, r = position, r_body
        for k, link in enumerate(self.links):
            o = add(o, mat_vec(r, link["offset"]))
            axes.append(mat_vec(r, link["axis"]))
            r = mat_mul(r, axis_angle(link["axis"], q[k]))
            origins.append(o)
            rots.append(r)
            coms.append(add(o, mat_vec(r, link["com"])))
        gripper = add(o, mat_vec(r, self.tool))
        return origins, axes, rots, coms, gripper

    def gravity_torques(self, frames):
        """Joint torques that hold the links against gravity."""
        origins, axes, _, coms, _ = frames
        tau = []
        for k in range(self.n):
            moment = [0.0, 0.0, 0.0]
            for j in range(k, self.n):
                weight = [0.0, 0.0, -self.links[j]["mass"] * G]
                moment = add(moment, cross(sub(coms[j], origins[k]), weight))
            tau.append(-dot(axes[k], moment))
        return tau

    def joint_inertias(self, frames):
        """Each joint's inertia about its axis with the joints after it locked (diagonal of
        the joint-space mass matrix), kg m^2."""
        origins, axes, rots, coms, _ = frames
        out = []
        for k in range(self.n):
            a = axes[k]
            total = 0.0
            for j in range(k, self.n):
                link = self.links[j]
                a_local = mat_t_vec(rots[j], a)
                total += sum(link["inertia"][i] * a_local[i] ** 2 for i in range(3))
                d = sub(coms[j], origins[k])
                perp = sub(d, scale(a, dot(d, a)))
                total += link["mass"] * dot(perp, perp)
            out.append(total)
        return out

    def wrench_generalised(self, position, r_body, frames, force, torque):
        """J^T F of a gripper wrench (world): body torque (body frame) and joint torques."""
        origins, axes, _, _, gripper = frames
        body = add(torque, cross(sub(gripper, position), force))
        joints = [dot(axes[k], add(torque, cross(sub(gripper, origins[k]), force))) for k in range(self.n)]
        return mat_t_vec(r_body, body), joints


# ---------- the follower's law ----------
class Follower:
    def __init__(self, p):
        c = p["control"]
        self.p = p
        self.c = c
        self.arm = Arm(p)
        self.n = self.arm.n
        self.mass = p["uav"]["mass"] + self.arm.mass
        self.inertia = list(p["uav"]["inertia"])
        self.la = p["uav"]["arm_length"]
        self.dt = 1.0 / p["timing"]["control_hz"]
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * c["follower_lpf_hz"] * self.dt)
        self.hover_thrust = (self.mass + p["object"]["mass"] / 2.0) * G
        self.q_ref = [math.radians(d) for d in p["arm"]["q_ref_deg"]]
        self.tare = None
        self.filtered = None
        self.seq = 0
        self.last = um.CommandV1(role=um.ROLE_FOLLOWER, n_joints=self.n)

    def _lee(self, pos, vel, r, omega, p_d, v_d, yaw_d, yaw_rate_d, extra_force):
        """Lee's SE(3) controller in acceleration form, as control/lee.rs."""
        c = self.c
        ex, ev = sub(pos, p_d), sub(vel, v_d)
        acc = [-c["lee_kx"][i] * ex[i] - c["lee_kv"][i] * ev[i] for i in range(3)]
        f = add(scale([acc[0], acc[1], acc[2] + G], self.mass), extra_force)
        horiz = math.hypot(f[0], f[1])
        fz = max(f[2], 1e-3)
        max_h = fz * math.tan(c["max_tilt"])
        if horiz > max_h:
            f[0] *= max_h / horiz
            f[1] *= max_h / horiz
        f[2] = fz
        b3 = scale(f, 1.0 / norm(f))
        b1c = [math.cos(yaw_d), math.sin(yaw_d), 0.0]
        b2 = cross(b3, b1c)
        b2 = scale(b2, 1.0 / norm(b2))
        b1 = cross(b2, b3)
        rd = [[b1[i], b2[i], b3[i]] for i in range(3)]
        rt = transpose(r)
        m = sub_mat(mat_mul(transpose(rd), r), mat_mul(rt, rd))
        e_r = [0.5 * m[2][1], 0.5 * m[0][2], 0.5 * m[1][0]]
        omega_d = mat_vec(mat_mul(rt, rd), [0.0, 0.0, yaw_rate_d])
        e_w = sub(omega, omega_d)
        wdot = [-c["lee_kr"][i] * e_r[i] - c["lee_kw"][i] * e_w[i] for i in range(3)]
        iw = [self.inertia[i] * omega[i] for i in range(3)]
        torque = add([self.inertia[i] * wdot[i] for i in range(3)], cross(omega, iw))
        thrust = f[0] * r[0][2] + f[1] * r[1][2] + f[2] * r[2][2]
        return thrust, torque

    def step(self, s):
        """The command answering state `s` (header and stamps filled by the caller's loop)."""
        c = self.c
        pos, vel, omega = list(s.position), list(s.velocity), list(s.omega)
        r = quat_to_matrix(*s.quaternion)
        roll = math.atan2(r[2][1], r[2][2])
        yaw = math.atan2(r[1][0], r[0][0])
        q = list(s.q)[: self.n]
        qd = list(s.qd)[: self.n]
        raw = list(s.wrench)
        frames = self.arm.frames(pos, r, q)
        if self.tare is None:
            # Tare at the first state: what the sensor reads while the pair hovers.
            self.tare = raw
            self.filtered = raw[:]
            self.p_ref = pos[:]
            self.yaw_ref = yaw
            body, joints = self.arm.wrench_generalised(pos, r, frames, raw[:3], raw[3:])
            self.tare_torque = body
            self.tare_joints = joints
            self.joint_inertia = self.arm.joint_inertias(frames)
        w = self.filtered
        for k in range(6):
            w[k] += self.alpha * (raw[k] - w[k])
        heading = rot_z(yaw)
        df = mat_t_vec(heading, [w[k] - self.tare[k] for k in range(3)])
        dm = mat_t_vec(heading, [w[3 + k] - self.tare[3 + k] for k in range(3)])
        # Admittance: the tared force moves the reference (the pitch torque counts along x).
        beta = c["beta"]
        v_d = mat_vec(heading, [beta * (df[0] + c["follower_pitch_torque_gain"] * dm[1]), beta * df[1], beta * df[2]])
        ymax = c["follower_max_yaw_rate"]
        yaw_rate_d = min(max(beta * dm[2], -ymax), ymax)
        self.p_ref = add(self.p_ref, scale(v_d, self.dt))
        self.yaw_ref += yaw_rate_d * self.dt
        # UAV: Lee SE(3) on the admittance reference; the tared load share fed forward.
        load = [0.0, 0.0, -self.tare[2]]
        thrust, torque = self._lee(pos, vel, r, omega, self.p_ref, v_d, self.yaw_ref, yaw_rate_d, load)
        cmd = um.CommandV1()
        # The load share's moment is fed forward on the joint axis, like its force in thrust.
        cmd.u[0] = thrust
        cmd.u[1] = (torque[0] - self.tare_torque[0]) / self.la
        cmd.u[2] = torque[1] / self.la
        cmd.u[3] = torque[2]
        # Arm: PD about the reference (first joint against the roll), gravity and the tared
        # load compensated.
        q_d = self.q_ref[:]
        qd_d = [0.0] * self.n
        if self.p["control"]["arm_roll_compensation"]:
            q_d[0] -= roll
            qd_d[0] = -omega[0]
        grav = self.arm.gravity_torques(frames)
        for k in range(self.n):
            m = self.joint_inertia[k]
            pd = -c["arm_kp"][k] * m * (q[k] - q_d[k]) - c["arm_kd"][k] * m * (qd[k] - qd_d[k])
            cmd.tau[k] = pd + grav[k] - self.tare_joints[k]
        cmd.ref_position[0], cmd.ref_position[1], cmd.ref_position[2] = self.p_ref
        cmd.ref_yaw = self.yaw_ref
        return cmd

    def hold(self):
        """The safe hold when the state is stale: hover thrust, no attitude torque, the last
        arm torques."""
        h = um.CommandV1.from_buffer_copy(self.last)
        h.u[0], h.u[1], h.u[2], h.u[3] = self.hover_thrust, 0.0, 0.0, 0.0
        h.flags |= um.COMMAND_HOLD
        return h


def sub_mat(a, b):
    return [[a[i][j] - b[i][j] for j in range(3)] for i in range(3)]


# ---------- the process: the same command line and loop duties as uam-follower ----------
def parse_args(argv):
    ap = argparse.ArgumentParser(
        prog="follower.py",
        description="Follower controller process in Python (started by `uam run --follower-cmd`)",
    )
    ap.add_argument("--instance", required=True)
    ap.add_argument("--role", default="follower", choices=["follower", "leader"])
    ap.add_argument("--params", required=True)
    ap.add_argument("--mode", default="lockstep", choices=["lockstep", "realtime"])
    ap.add_argument("--strategy", default="sleep")
    ap.add_argument("--stats")
    ap.add_argument("--cpu", type=int)
    ap.add_argument("--fifo-priority", type=int)
    ap.add_argument("--no-rt", action="store_true")
    ap.add_argument("--startup-timeout-ms", type=int, default=20_000)
    ap.add_argument("--peer-timeout-ms", type=int, default=2_000)
    ap.add_argument("--spin-us", type=int, default=150)
    ap.add_argument("--offset-us", type=int)
    ap.add_argument("--rate", type=float, help="control rate, Hz (default: the parameter file's)")
    a = ap.parse_args(argv)
    if a.role != "follower":
        ap.error("this example is a follower: --role must be `follower`")
    return a


_stop = []


def _on_signal(sig, _frame):
    _stop.append(sig)


class Loop:
    """What the Rust harness (uam_node::serve_controller) does around a law."""

    def __init__(self, a, p, law):
        self.a = a
        self.law = law
        self.n = law.n
        hz = a.rate or p["timing"]["control_hz"]
        self.period_ns = int(round(1e9 / hz))
        self.stale_ns = p["timing"]["stale_periods"] * self.period_ns
        event = a.strategy == "event"
        self.event = event
        default_offset = 0 if event else self.period_ns // 2
        off = a.offset_us * 1000 if a.offset_us is not None else default_offset
        self.offset_ns = min(off, self.period_ns - 1)
        self.node = um.node(a.instance, "uam-follower")
        self.rx = um.Rx(self.node, um.service_name(a.instance, um.ROLE_FOLLOWER, "state"), um.StateV2)
        self.tx = um.Tx(
            self.node, um.service_name(a.instance, um.ROLE_FOLLOWER, "command"), um.CommandV1, notify=event
        )
        self.io = um.io_counters()
        self.knobs = apply_knobs(a)
        cpu = a.cpu if any(k["knob"].startswith("cpu affinity") and k["applied"] for k in self.knobs) else None
        self.stats = um.LatencyStats("follower", self.period_ns, cpu)
        self.last_seq = None
        self.seq = 0

    def fresh(self):
        """The newest valid waiting state (older ones are superseded), counting rejects."""
        fresh = None
        for s in self.rx.drain():
            why = um.validate_state(s, um.ROLE_FOLLOWER, self.n, self.last_seq)
            if why is None:
                self.last_seq = s.seq
                self.io["received"] += 1
                fresh = s
            else:
                self.io["rejected_" + why] += 1
        return fresh

    def answer(self, s, recv_ns):
        if s.source == um.SOURCE_SENSORS:
            # Raw samples need an estimator (the Rust controllers have uam_tick::Estimation);
            # this example flies true or estimated states only.
            raise RuntimeError("the states are raw sensor samples (--sensors realistic): "
                               "this follower flies true or estimated states only")
        self.stats.record_span("ipc_state", s.stamp_pub_ns, recv_ns)
        cmd = self.law.step(s)
        self.seq += 1
        cmd.seq = self.seq
        cmd.state_seq = s.seq
        cmd.stamp_state_pub_ns = s.stamp_pub_ns
        cmd.stamp_state_recv_ns = recv_ns
        cmd.role = um.ROLE_FOLLOWER
        cmd.n_joints = self.n
        self.law.last = cmd
        cmd.stamp_pub_ns = um.now_ns()
        self.tx.send(cmd)
        self.io["sent"] += 1

    def hold(self, s):
        h = self.law.hold()
        self.seq += 1
        h.seq = self.seq
        h.state_seq = s.seq
        h.stamp_state_pub_ns = s.stamp_pub_ns
        self.law.last = h
        h.stamp_pub_ns = um.now_ns()
        self.tx.send(h)
        self.io["sent"] += 1
        self.io["holds"] += 1

    def run(self):
        """Returns "completed", "stopped", or raises with the reason."""
        start = um.now_ns()
        last = None
        last_fresh = start
        startup_ns = self.a.startup_timeout_ms * 1_000_000
        peer_ns = self.a.peer_timeout_ms * 1_000_000

        def silent(now):
            if last is None and now - start > startup_ns:
                raise RuntimeError(f"no state from the plant within {(now - start) * 1e-9:.1f} s of start")
            if last is not None and now - last_fresh > peer_ns:
                raise RuntimeError(
                    f"no state from the plant for {(now - last_fresh) * 1e-9:.1f} s (last state seq {last.seq})"
                )

        if self.a.mode == "lockstep":
            spin_ns = self.a.spin_us * 1000
            idle_since = None
            while True:
                if _stop:
                    return "stopped"
                t0 = um.now_ns()
                s = self.fresh()
                if s is not None:
                    idle_since = None
                    self.answer(s, t0)
                    self.stats.record_compute(t0, um.now_ns())
                    last, last_fresh = s, t0
                    if s.flags & um.STATE_LAST:
                        return "completed"
                    continue
                silent(t0)
                # Yield-poll first (the plant's next state comes within a tick), then sleep in
                # 20 us steps (uam_node::Poller).
                idle_since = idle_since or t0
                if t0 - idle_since < spin_ns:
                    os.sched_yield()
                else:
                    time.sleep(20e-6)
        # Realtime: absolute deadlines k * period + offset on CLOCK_MONOTONIC (uam_rt::Pacer).
        stale = False
        cycle = (um.now_ns() - self.offset_ns) // self.period_ns + 1
        while True:
            if _stop:
                return "stopped"
            deadline = cycle * self.period_ns + self.offset_ns
            now = um.now_ns()
            skipped = 0
            if now >= deadline + self.period_ns:
                skipped = (now - deadline) // self.period_ns
                cycle += skipped
                deadline = cycle * self.period_ns + self.offset_ns
            overrun = now > deadline
            if not overrun:
                sleep_until(deadline)
            s = None
            if self.event:
                # Event-driven: the state is expected at the deadline (the plant's tick plus
                # the offset); poll for it, yielding the core, until half a period after.
                bound = deadline + self.period_ns // 2
                while s is None and um.now_ns() < bound and not _stop:
                    s = self.fresh()
                    if s is None:
                        os.sched_yield()
            woke = um.now_ns()
            self.stats.record_tick(deadline, woke, skipped, overrun)
            cycle += 1
            t0 = woke
            if s is None:
                s = self.fresh()
            if s is not None:
                self.answer(s, t0)
                self.stats.record_compute(t0, um.now_ns())
                last, last_fresh, stale = s, t0, False
                if s.flags & um.STATE_LAST:
                    return "completed"
                continue
            if last is not None and t0 - last_fresh > self.stale_ns:
                # Stale input: the safe hold, every period, until states return.
                if not stale:
                    self.io["stale_entries"] += 1
                    stale = True
                self.io["stale_periods"] += 1
                self.hold(last)
                self.stats.record_compute(t0, um.now_ns())
            silent(t0)


# ---------- realtime knobs and sleeping, through libc ----------
_libc = ctypes.CDLL(None, use_errno=True)


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def sleep_until(t_ns):
    """clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME): no drift, no rounding."""
    ts = _Timespec(t_ns // 1_000_000_000, t_ns % 1_000_000_000)
    while _libc.clock_nanosleep(time.CLOCK_MONOTONIC, 1, ctypes.byref(ts), None) == 4:  # EINTR
        if _stop:
            return


def _knob(name, f):
    try:
        f()
        return dict(knob=name, applied=True, error=None)
    except OSError as e:
        return dict(knob=name, applied=False, error=os.strerror(e.errno) if e.errno else str(e))


def apply_knobs(a):
    """uam_node::knobs_for: SCHED_FIFO, mlockall and pinning in realtime; 1 ns timer slack always.
    A refused knob is a warning, never fatal."""

    def libc_call(rc_fn):
        def f():
            if rc_fn() != 0:
                err = ctypes.get_errno()
                raise OSError(err, os.strerror(err))

        return f

    knobs = []
    rt = a.mode == "realtime" and not a.no_rt
    if rt:
        prio = a.fifo_priority if a.fifo_priority is not None else 70
        knobs.append(
            _knob(
                f"SCHED_FIFO priority {prio}",
                lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio)),
            )
        )
        knobs.append(_knob("mlockall", libc_call(lambda: _libc.mlockall(3))))  # MCL_CURRENT|FUTURE
    if a.cpu is not None:
        knobs.append(_knob(f"cpu affinity {a.cpu}", lambda: os.sched_setaffinity(0, {a.cpu})))
    knobs.append(_knob("timer slack 1 ns", libc_call(lambda: _libc.prctl(29, 1, 0, 0, 0))))
    for k in knobs:
        if not k["applied"]:
            print(f"uam-follower (python): warning: {k['knob']}: refused ({k['error']})", file=sys.stderr)
    return knobs


def main(argv):
    a = parse_args(argv)
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    try:
        with open(a.params, "rb") as f:
            p = tomllib.load(f)
        loop = Loop(a, p, Follower(p))
    except Exception as e:  # one line, as the Rust binaries print their error chain
        print(f"error: {type(e).__name__}: {e}".replace("\n", " "), file=sys.stderr)
        return 1
    print(f"ready uam-follower {os.getpid()}", flush=True)
    try:
        end = loop.run()
        code = 0
    except Exception as e:
        end = f"{type(e).__name__}: {e}".replace("\n", " ")
        code = 1
    if a.stats:
        try:
            um.write_stats(a.stats, "follower", a.mode, end, loop.io, loop.knobs, loop.stats)
        except OSError as e:
            print(f"uam-follower (python): writing stats: {e}", file=sys.stderr)
    if code:
        print(f"error: {end}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
