#!/usr/bin/env python3
"""A hardware bridge for poke in Python: replaces sim_robot in realtime mode.

Written from contract/CONTRACT.md alone ("Writing a bridge to the real
robot"); the only dependency besides the standard library is the iceoryx2
0.10 Python package. The robot is a loopback kinematic servo model: each
joint's position integrates the commanded velocity (or moves towards a
commanded position at the joint's speed limit), clamped to the joint limits
of the robot description. A real bridge replaces `LoopbackServos` with the
robot's API: read the encoders, write the joint commands, every 1 ms.

Usage (from the checkout, with the venv the tests create):

    target/pyvenv/bin/python bridges/python/bridge.py --domain D --robot pa10

See README.md next to this file.
"""

import argparse
import ctypes
import ctypes.util
import gc
import json
import math
import os
import queue
import signal
import sys
import threading
import time
import tomllib
from pathlib import Path

import iceoryx2 as iox2

# --- The contract (CONTRACT.md) ---------------------------------------------

CONTRACT_VERSION = 1
MAX_JOINTS = 7

# "Timing rules"
TICK_NS = 1_000_000
COMMAND_MAX_AGE_TICKS = 5
COMMAND_WATCHDOG_TICKS = 20
HEARTBEAT_PERIOD_NS = 100_000_000
SERVICE_CREATION_TIMEOUT_NS = 10_000_000_000
SERVICE_OPEN_RETRY_NS = 5_000_000_000
SERVICE_OPEN_RETRY_EVERY_S = 0.020

# "Topics and services"
JOINT_STATE = "poke/hw/joint_state"
JOINT_STATE_READY = "poke/hw/joint_state_ready"
JOINT_COMMAND = "poke/ctl/joint_command"
HEARTBEAT = "poke/health/heartbeat"

# "JointState": flags
AT_LIMIT = 1
COMMAND_TIMEOUT = 2
COMMAND_REJECTED = 4
AT_LIMIT_MARGIN_RAD = math.radians(0.1)

# "JointCommand": CommandMode codes
MODE_VELOCITY = 0
MODE_POSITION = 1

# "Heartbeat": ProcessKind and ProcessState codes
PROCESS_HARDWARE = 0
STATE_STARTING, STATE_READY, STATE_STOPPING, STATE_FAULT = 0, 1, 2, 3


def type_name(name):
    """The versioned iceoryx2 type name of a contract message ("Type names and versions")."""
    return f"poke.v{CONTRACT_VERSION}.{name}"


class Stamp(ctypes.Structure):
    """`Stamp`: robot time (ns) and the publisher's message count."""

    _fields_ = [("t_ns", ctypes.c_uint64), ("seq", ctypes.c_uint64)]

    @staticmethod
    def type_name():
        return type_name("Stamp")


class JointState(ctypes.Structure):
    """`JointState`: hardware -> all, every tick."""

    _fields_ = [
        ("stamp", Stamp),
        ("tick", ctypes.c_uint64),
        ("n_joints", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("position", ctypes.c_double * MAX_JOINTS),
        ("velocity", ctypes.c_double * MAX_JOINTS),
        ("rejected_commands", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name():
        return type_name("JointState")


class JointCommand(ctypes.Structure):
    """`JointCommand`: rt_control -> hardware, every tick."""

    _fields_ = [
        ("stamp", Stamp),
        ("tick", ctypes.c_uint64),
        ("n_joints", ctypes.c_uint32),
        ("mode", ctypes.c_uint32),
        ("value", ctypes.c_double * MAX_JOINTS),
    ]

    @staticmethod
    def type_name():
        return type_name("JointCommand")


class Heartbeat(ctypes.Structure):
    """`Heartbeat`: every process -> launcher, every HEARTBEAT_PERIOD_NS."""

    _fields_ = [
        ("stamp", Stamp),
        ("process", ctypes.c_uint32),
        ("pid", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("n_counters", ctypes.c_uint32),
        ("robot_time_ns", ctypes.c_uint64),
        ("counters", ctypes.c_uint64 * 8),
        ("detail", ctypes.c_uint8 * 96),
    ]

    @staticmethod
    def type_name():
        return type_name("Heartbeat")


# Sizes and alignments of "Type names and versions": iceoryx2 refuses a
# service whose types differ, but a wrong layout should fail here, by name.
for _t, _size in ((Stamp, 16), (JointState, 152), (JointCommand, 88), (Heartbeat, 200)):
    assert ctypes.sizeof(_t) == _size and ctypes.alignment(_t) == 8, (_t.__name__, ctypes.sizeof(_t))

# --- Time ---------------------------------------------------------------------

_libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
_CLOCK_MONOTONIC = time.CLOCK_MONOTONIC
_TIMER_ABSTIME = 1
_EINTR = 4


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


_libc.clock_nanosleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
_libc.clock_nanosleep.restype = ctypes.c_int


def monotonic_ns():
    """CLOCK_MONOTONIC in ns: the robot time of realtime mode."""
    return time.clock_gettime_ns(_CLOCK_MONOTONIC)


class PeriodicClock:
    """A 1 ms clock sleeping to absolute CLOCK_MONOTONIC deadlines
    (clock_nanosleep with TIMER_ABSTIME), so the period does not drift with
    the loop's run time. A loop that wakes past its next deadline is told
    how many periods it missed (overruns), and the clock keeps the phase."""

    def __init__(self, period_ns):
        self.period_ns = period_ns
        self.next_ns = monotonic_ns() + period_ns
        self._ts = _Timespec()
        self._ts_ref = ctypes.byref(self._ts)

    def wait(self, stop):
        """Sleeps to the next deadline: (ns woken after it, periods missed)."""
        overruns = 0
        now = monotonic_ns()
        if now > self.next_ns + self.period_ns:
            overruns = (now - self.next_ns) // self.period_ns
            self.next_ns += overruns * self.period_ns
        self._ts.tv_sec, self._ts.tv_nsec = divmod(self.next_ns, 1_000_000_000)
        while _libc.clock_nanosleep(_CLOCK_MONOTONIC, _TIMER_ABSTIME, self._ts_ref, None) == _EINTR:
            if stop.requested:
                break
        late = monotonic_ns() - self.next_ns
        self.next_ns += self.period_ns
        return late, overruns


class TickClock:
    """The servo loop's clock ("Timing rules", TICK_NS): one tick per period
    of wall time, also when the loop ran late. The periods a late loop
    missed are handed out at once, one per `next_tick` without sleeping (at
    most MAX_CATCH_UP after one wake-up; the rest are dropped and counted),
    so `tick` counts milliseconds and the missed states come in a burst."""

    MAX_CATCH_UP = 100

    def __init__(self, period_ns):
        self.clock = PeriodicClock(period_ns)
        self.behind = 0
        self.made_up = 0
        self.dropped = 0

    def next_tick(self, stop):
        """Returns at the next tick's time: the ns it woke after the
        deadline, or None for a tick made up without sleeping."""
        if self.behind > 0:
            self.behind -= 1
            return None
        late, missed = self.clock.wait(stop)
        self.behind = min(missed, self.MAX_CATCH_UP)
        self.made_up += self.behind
        self.dropped += missed - self.behind
        return late


# --- The robot ----------------------------------------------------------------


class JointLimits:
    """Position limits (rad) and speed limit (rad/s) of one joint."""

    def __init__(self, name, lo, hi, max_velocity):
        self.name, self.min, self.max, self.max_velocity = name, lo, hi, max_velocity


def load_robot(path):
    """The joints of a robot description (robots/*.toml, read with tomllib):
    limits from min_deg, max_deg, max_velocity_deg_s; the start posture from
    control.ready_deg (home_deg without it); the encoder resolution from
    servo.pulses_per_degree (0: none)."""
    with open(path, "rb") as f:
        desc = tomllib.load(f)
    joints = desc.get("joint", [])
    if not 1 <= len(joints) <= MAX_JOINTS:
        raise ValueError(f"{path}: {len(joints)} [[joint]] entries: must be in 1..={MAX_JOINTS}")
    limits = []
    for i, j in enumerate(joints):
        lim = JointLimits(
            j.get("name", f"joint{i}"),
            math.radians(j["min_deg"]),
            math.radians(j["max_deg"]),
            math.radians(j["max_velocity_deg_s"]),
        )
        if not (math.isfinite(lim.min) and math.isfinite(lim.max) and lim.min < lim.max):
            raise ValueError(f"{path}: joint[{i}] min_deg/max_deg = {j['min_deg']}/{j['max_deg']}: must be finite, min < max")
        if not (math.isfinite(lim.max_velocity) and lim.max_velocity > 0):
            raise ValueError(f"{path}: joint[{i}].max_velocity_deg_s = {j['max_velocity_deg_s']}: must be finite and > 0")
        limits.append(lim)
    start_deg = desc.get("control", {}).get("ready_deg") or [j.get("home_deg", 0.0) for j in joints]
    if len(start_deg) != len(joints):
        raise ValueError(f"{path}: control.ready_deg has {len(start_deg)} entries: must be {len(joints)}")
    start = [min(max(math.radians(d), l.min), l.max) for d, l in zip(start_deg, limits)]
    pulses_per_degree = float(desc.get("servo", {}).get("pulses_per_degree", 0.0))
    return desc.get("name", Path(path).stem), limits, start, pulses_per_degree


class LoopbackServos:
    """A kinematic stand-in for the robot's joint controllers: each joint
    follows the active command exactly, one 1 ms step per tick. Velocity
    mode integrates the velocity; position mode moves towards the position at
    the joint's speed limit. Positions stay inside the joint limits; the
    encoders quantize them to the description's pulses per degree."""

    def __init__(self, limits, start, pulses_per_degree):
        self.limits = limits
        self.q = list(start)
        self.qdot = [0.0] * len(limits)
        self.pulses_per_rad = pulses_per_degree * 180.0 / math.pi

    def step(self, mode, value, dt):
        for i, lim in enumerate(self.limits):
            q0 = self.q[i]
            if mode == MODE_POSITION:
                step = max(-lim.max_velocity * dt, min(lim.max_velocity * dt, value[i] - q0))
                q = q0 + step
            else:
                q = q0 + value[i] * dt
            q = min(max(q, lim.min), lim.max)
            self.q[i] = q
            self.qdot[i] = (q - q0) / dt

    def encoders(self):
        """Positions as the encoders report them (rad)."""
        if self.pulses_per_rad <= 0:
            return self.q
        k = self.pulses_per_rad
        return [round(q * k) / k for q in self.q]

    def at_limit(self):
        return any(q - l.min <= AT_LIMIT_MARGIN_RAD or l.max - q <= AT_LIMIT_MARGIN_RAD for q, l in zip(self.q, self.limits))


# --- Command checks ("JointCommand") ------------------------------------------


class Counters:
    """The hardware row of the heartbeat's counters, in CONTRACT.md's order."""

    def __init__(self):
        self.ticks = 0
        self.applied = 0
        self.rejected = 0
        self.clamped = 0
        self.stale = 0
        self.timeouts = 0
        self.resets = 0
        self.frames = 0

    def as_list(self):
        return [self.ticks, self.applied, self.rejected, self.clamped, self.stale, self.timeouts, self.resets, self.frames]


# The reasons a command is rejected, in the order of the checks
# ("JointCommand": mode, n_joints, future tick, stale tick, finite values,
# position limits). Each names the field or the rule; the log tags every
# rejection with its reason's word.
REJECTION_KINDS = ("mode", "n_joints", "future", "stale", "finite", "limit")


class CommandGate:
    """Checks each tick's newest command and decides what the joints follow:
    an accepted command (velocities clamped) until the next one, a hold on a
    rejection, and a hold once the watchdog runs out."""

    def __init__(self, limits, counters, log):
        self.limits = limits
        self.n = len(limits)
        self.counters = counters
        self.log = log
        self.mode = MODE_VELOCITY
        self.value = [0.0] * self.n
        self.holding = True
        self.last_applied_tick = None
        self.rejected_total = 0
        self.flags = 0

    def _hold(self):
        self.mode = MODE_VELOCITY
        self.value = [0.0] * self.n
        self.holding = True

    def check(self, cmd, k):
        """None if `cmd` passes at hardware tick `k` (the latest published
        tick), else (kind, reason): kind one of REJECTION_KINDS, reason the
        text naming the field, its value and the allowed range."""
        if cmd.mode not in (MODE_VELOCITY, MODE_POSITION):
            return "mode", f"mode = {cmd.mode}: must be 0 (velocity) or 1 (position)"
        if cmd.n_joints != self.n:
            return "n_joints", f"n_joints = {cmd.n_joints}: robot has {self.n} joints"
        if cmd.tick > k:
            return "future", f"tick = {cmd.tick}: in the future: must be <= the current tick {k}"
        if k - cmd.tick > COMMAND_MAX_AGE_TICKS:
            return "stale", f"tick = {cmd.tick}: stale: must be in {max(k - COMMAND_MAX_AGE_TICKS, 0)}..={k} (current tick {k}, max age {COMMAND_MAX_AGE_TICKS} ticks)"
        for i in range(self.n):
            if not math.isfinite(cmd.value[i]):
                return "finite", f"value[{i}] = {cmd.value[i]}: must be finite"
        if cmd.mode == MODE_POSITION:
            for i, lim in enumerate(self.limits):
                v = cmd.value[i]
                if v < lim.min or v > lim.max:
                    return "limit", f"value[{i}] = {v} rad: must be in [{lim.min}, {lim.max}] rad (joint limits)"
        return None

    def apply(self, cmd, k):
        """Takes the newest command of tick `k` (None: none arrived).

        Counting ("JointCommand", realtime): an accepted command counts as
        applied, a clamped one also as clamped; every rejection counts in
        `rejected_commands`; one for an old tick counts in "stale commands",
        every other in "commands rejected". A timeout counts once each time the
        watchdog stops joints that were following an accepted command."""
        self.flags = 0
        applied = False
        if cmd is not None:
            problem = self.check(cmd, k)
            if problem is None:
                values = [cmd.value[i] for i in range(self.n)]
                clamped = False
                if cmd.mode == MODE_VELOCITY:
                    for i, lim in enumerate(self.limits):
                        if abs(values[i]) > lim.max_velocity:
                            values[i] = math.copysign(lim.max_velocity, values[i])
                            clamped = True
                self.mode, self.value, self.holding = cmd.mode, values, False
                self.last_applied_tick = k
                self.counters.applied += 1
                applied = True
                if clamped:
                    self.counters.clamped += 1
                    self.flags |= COMMAND_REJECTED
            else:
                kind, reason = problem
                self.rejected_total += 1
                # Counted apart (CONTRACT.md, "Counting"): an old tick is
                # stale, every other reason rejected.
                if kind == "stale":
                    self.counters.stale += 1
                else:
                    self.counters.rejected += 1
                self.flags |= COMMAND_REJECTED
                self._hold()
                self.log.rejection(k, kind, reason)
        expired = self.last_applied_tick is None or k - self.last_applied_tick > COMMAND_WATCHDOG_TICKS
        if expired and not applied:
            if not self.holding:
                self.counters.timeouts += 1
            self._hold()
            self.flags |= COMMAND_TIMEOUT


class RejectionLog:
    """The rejections' log, written off the real-time path: the loop only
    counts and queues lines; a thread of its own writes them to stderr.
    The first FIRST_PER_KIND rejections of each reason are logged one by
    one (tick, reason word, the text naming the field); after those, one
    line per reason every RATE_PERIOD_NS with the number and rate since the
    last such line and the latest text."""

    FIRST_PER_KIND = 5
    RATE_PERIOD_NS = 1_000_000_000

    def __init__(self):
        self.count = dict.fromkeys(REJECTION_KINDS, 0)
        self.unlogged = dict.fromkeys(REJECTION_KINDS, 0)
        self.latest = dict.fromkeys(REJECTION_KINDS, "")
        self.since_ns = monotonic_ns()
        self.lines = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._write, name="bridge.log", daemon=True)

    def start(self):
        """Starts the writing thread (after the loop's priority is set, so
        that it holds the interpreter lock only at that priority)."""
        self.since_ns = monotonic_ns()
        self.thread.start()

    def rejection(self, tick, kind, reason):
        self.count[kind] += 1
        if self.count[kind] <= self.FIRST_PER_KIND:
            self.lines.put(f"bridge: tick {tick}: command rejected ({kind}): {reason}")
        else:
            self.unlogged[kind] += 1
            self.latest[kind] = f"tick {tick}: {reason}"

    def tick(self, now_ns, last=False):
        """Queues the rate lines once per RATE_PERIOD_NS (and the `last`
        ones at once)."""
        span_ns = max(now_ns - self.since_ns, 1)
        if span_ns < self.RATE_PERIOD_NS and not last:
            return
        self.since_ns = now_ns
        for kind, n in self.unlogged.items():
            if n:
                self.lines.put(
                    f"bridge: {n} more commands rejected ({kind}) in {span_ns * 1e-9:.1f} s, {n / (span_ns * 1e-9):.0f}/s "
                    f"({self.count[kind]} since start); latest: {self.latest[kind]}"
                )
                self.unlogged[kind] = 0

    def stop(self):
        """Queues the last rate lines and waits for the thread to write them."""
        self.tick(monotonic_ns(), last=True)
        self.lines.put(None)
        if self.thread.is_alive():
            self.thread.join(timeout=2.0)

    def _write(self):
        while True:
            line = self.lines.get()
            if line is None:
                return
            print(line, file=sys.stderr, flush=True)


# --- The ports ------------------------------------------------------------------


def domain_config(domain):
    """The iceoryx2 configuration of a domain ("Domains")."""
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(f"poke_{domain}_")
    config.global_cfg.creation_timeout = iox2.Duration.from_nanos(SERVICE_CREATION_TIMEOUT_NS)
    return config


def open_service(what, build):
    """Retries opening a service for SERVICE_OPEN_RETRY_NS ("Timing rules")."""
    deadline = monotonic_ns() + SERVICE_OPEN_RETRY_NS
    while True:
        try:
            return build()
        except Exception as e:  # iceoryx2's open-or-create errors
            if monotonic_ns() > deadline:
                raise RuntimeError(f"cannot open service {what}: {e!r}") from e
            time.sleep(SERVICE_OPEN_RETRY_EVERY_S)


def topic(node, name, payload, buffer, history, publishers):
    """A publish-subscribe service with the settings of "Quality of service"."""

    def build():
        return (
            node.service_builder(iox2.ServiceName.new(name))
            .publish_subscribe(payload)
            .subscriber_max_buffer_size(buffer)
            .history_size(history)
            .max_publishers(publishers)
            .max_subscribers(16)
            .max_nodes(32)
            .subscriber_max_borrowed_samples(2)
            .enable_safe_overflow(True)
            .open_or_create()
        )

    return open_service(name, build)


def event(node, name):
    """An event service with the settings of "Quality of service"."""

    def build():
        return (
            node.service_builder(iox2.ServiceName.new(name))
            .event()
            .max_listeners(16)
            .max_notifiers(16)
            .max_nodes(32)
            .event_id_max_value(255)
            .disable_deadline()
            .disable_notifier_created_event()
            .disable_notifier_dropped_event()
            .disable_notifier_dead_event()
            .open_or_create()
        )

    return open_service(name, build)


class HeartbeatPublisher:
    """The bridge's heartbeat: at least every HEARTBEAT_PERIOD_NS, and at once
    when its state changes."""

    def __init__(self, node):
        self.publisher = topic(node, HEARTBEAT, Heartbeat, 64, 0, 16).publisher_builder().create()
        self.beat = Heartbeat(process=PROCESS_HARDWARE, pid=os.getpid(), state=STATE_STARTING, n_counters=8)
        self.seq = 0
        self.last_ns = 0

    def set_state(self, state, detail):
        changed = self.beat.state != state
        self.beat.state = state
        data = detail.encode("utf-8")[:95]
        ctypes.memset(self.beat.detail, 0, 96)
        ctypes.memmove(self.beat.detail, data, len(data))
        if changed:
            self.send()

    def set_counters(self, robot_time_ns, counters):
        """`robot_time_ns` (the latest JointState stamp) and the hardware row
        of counters (a Counters)."""
        self.beat.robot_time_ns = robot_time_ns
        for i, c in enumerate(counters.as_list()):
            self.beat.counters[i] = c

    def tick(self, now_ns, robot_time_ns, counters):
        """Called every tick: publishes once HEARTBEAT_PERIOD_NS has passed
        since the last heartbeat, with the counters as of now."""
        if now_ns - self.last_ns >= HEARTBEAT_PERIOD_NS:
            self.set_counters(robot_time_ns, counters)
            self.send()

    def send(self):
        """Publishes now; `stamp.seq` counts the heartbeats from 0."""
        now = monotonic_ns()
        self.beat.stamp.t_ns = now
        self.beat.stamp.seq = self.seq
        self.seq += 1
        self.last_ns = now
        self.publisher.send_copy(self.beat)


class Termination:
    """SIGINT/SIGTERM ask the loop to stop."""

    def __init__(self):
        self.requested = False
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, _sig, _frame):
        self.requested = True


# --- The process ----------------------------------------------------------------


def parse_args(argv):
    checkout = Path(__file__).resolve().parent.parent.parent
    p = argparse.ArgumentParser(
        prog="bridge.py",
        description="poke hardware bridge (realtime mode) with a loopback kinematic servo model, in Python.",
    )
    p.add_argument("--domain", default="default", metavar="NAME", help="iceoryx2 domain (default: default)")
    p.add_argument("--robot", default="hoap3", metavar="NAME|FILE", help="robot description: robots/NAME.toml or a path (default: hoap3)")
    p.add_argument("--data", default=os.environ.get("POKE_DATA", str(checkout)), metavar="DIR", help="directory with robots/ (default: $POKE_DATA, else the checkout)")
    p.add_argument("--rt-priority", type=int, default=0, metavar="0..=99", help="SCHED_FIFO priority of the loop; 0 keeps normal scheduling (default: 0)")
    p.add_argument("--stats", metavar="FILE", help="write the loop's timing statistics (JSON) to FILE on exit")
    p.add_argument("--realtime", action="store_true", help="accepted for sim_robot's command line: realtime is the only mode")
    p.add_argument("--no-camera", action="store_true", help="accepted for sim_robot's command line: the bridge has no camera")
    args = p.parse_args(argv)
    if not (1 <= len(args.domain) <= 48 and all(c.isascii() and (c.isalnum() or c in "_-") for c in args.domain)):
        p.error(f"--domain {args.domain!r}: must be 1..=48 characters of A-Z a-z 0-9 _ -")
    if not 0 <= args.rt_priority <= 99:
        p.error(f"--rt-priority {args.rt_priority}: must be in 0..=99")
    robot = args.robot
    args.robot_path = Path(robot) if robot.endswith(".toml") or "/" in robot else Path(args.data) / "robots" / f"{robot}.toml"
    return args


def set_priority(priority):
    """SCHED_FIFO at `priority` with the memory locked (mlockall), or a
    warning naming what failed; 0 keeps normal scheduling."""
    if priority == 0:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as e:
        print(f"bridge: warning: SCHED_FIFO priority {priority} not set ({e}); running with normal scheduling", file=sys.stderr, flush=True)
        return
    mcl_current, mcl_future = 1, 2
    if _libc.mlockall(mcl_current | mcl_future) != 0:
        err = ctypes.get_errno()
        print(f"bridge: warning: mlockall failed ({os.strerror(err)}); memory is not locked", file=sys.stderr, flush=True)


def run(args):
    stop = Termination()
    config = domain_config(args.domain)
    node = iox2.NodeBuilder.new().name(iox2.NodeName.new("hardware")).config(config).signal_handling_mode(iox2.SignalHandlingMode.Disabled).create(iox2.ServiceType.Ipc)
    heartbeat = HeartbeatPublisher(node)
    heartbeat.set_state(STATE_STARTING, "loading the robot description")
    try:
        robot_name, limits, start, pulses_per_degree = load_robot(args.robot_path)
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as e:
        heartbeat.set_state(STATE_FAULT, f"robot description: {e}")
        raise RuntimeError(f"--robot {args.robot}: {args.robot_path}: {e!r}") from e
    n = len(limits)

    # Every port exists before the loop: iceoryx2 connects lazily.
    state_pub = topic(node, JOINT_STATE, JointState, 128, 1, 1).publisher_builder().create()
    state_ready = event(node, JOINT_STATE_READY).notifier_builder().default_event_id(iox2.EventId.new(0)).create()
    command_sub = topic(node, JOINT_COMMAND, JointCommand, 4, 0, 2).subscriber_builder().create()

    counters = Counters()
    servos = LoopbackServos(limits, start, pulses_per_degree)
    rejection_log = RejectionLog()
    gate = CommandGate(limits, counters, rejection_log)
    state = JointState(n_joints=n)
    newest = JointCommand()

    def publish(tick, flags):
        t_ns = monotonic_ns()
        pos = servos.encoders()
        for i in range(n):
            state.position[i] = pos[i]
            state.velocity[i] = servos.qdot[i]
        state.stamp.t_ns = t_ns
        state.stamp.seq = tick  # one state per tick from tick 0: the count of states
        state.tick = tick
        state.flags = flags | (AT_LIMIT if servos.at_limit() else 0)
        state.rejected_commands = gate.rejected_total
        state_pub.send_copy(state)
        state_ready.notify()
        return t_ns

    set_priority(args.rt_priority)
    rejection_log.start()
    heartbeat.set_state(STATE_READY, f"{robot_name} realtime python loopback")
    print(f"bridge: ready: robot {robot_name} ({n} joints), realtime mode, domain {args.domain}", file=sys.stderr, flush=True)
    gc.collect()
    gc.freeze()

    tick = 0
    robot_time = publish(tick, COMMAND_TIMEOUT)
    # Realtime ticks count milliseconds ("Timing rules", TICK_NS): the
    # periods a late loop missed are made up at once, not skipped.
    clock = TickClock(TICK_NS)
    first_ns = robot_time
    max_gap_ns = 0
    max_gap_tick = 0
    gaps_over_2ms = 0
    gaps_over_stale = 0
    late_sum_ns = 0
    max_late_ns = 0
    wakeups = 0
    dt = TICK_NS * 1e-9
    while not stop.requested:
        late = clock.next_tick(stop)
        if late is not None:
            wakeups += 1
            late_sum_ns += late
            max_late_ns = max(max_late_ns, late)
        # The newest command wins; older ones of the period are dropped.
        got = False
        while True:
            sample = command_sub.receive()
            if sample is None:
                break
            ctypes.memmove(ctypes.byref(newest), sample.payload_ptr, ctypes.sizeof(JointCommand))
            got = True
            del sample
        gate.apply(newest if got else None, tick)
        servos.step(gate.mode, gate.value, dt)
        tick += 1
        counters.ticks = tick
        t = publish(tick, gate.flags)
        gap = t - robot_time
        robot_time = t
        if gap > max_gap_ns:
            max_gap_ns, max_gap_tick = gap, tick
        gaps_over_2ms += gap > 2 * TICK_NS
        gaps_over_stale += gap > 10 * TICK_NS
        heartbeat.tick(t, robot_time, counters)
        rejection_log.tick(t)

    heartbeat.set_counters(robot_time, counters)
    heartbeat.set_state(STATE_STOPPING, "terminated")
    rejection_log.stop()
    span_s = (robot_time - first_ns) * 1e-9
    stats = {
        "ticks": tick,
        "span_s": round(span_s, 3),
        "rate_hz": round(tick / span_s, 1) if span_s > 0 else 0.0,
        "max_gap_ms": round(max_gap_ns * 1e-6, 3),
        "max_gap_tick": max_gap_tick,
        "gaps_over_2ms": gaps_over_2ms,
        "gaps_over_10ms": gaps_over_stale,
        "periods_made_up": clock.made_up,
        "periods_dropped": clock.dropped,
        "mean_wakeup_late_us": round(late_sum_ns / max(wakeups, 1) * 1e-3, 1),
        "max_wakeup_late_us": round(max_late_ns * 1e-3, 1),
        "commands_applied": counters.applied,
        "commands_rejected": counters.rejected,
        "commands_clamped": counters.clamped,
        "stale_commands": counters.stale,
        "command_timeouts": counters.timeouts,
    }
    print(f"bridge: stopped at tick {tick}: {json.dumps(stats)}", file=sys.stderr, flush=True)
    if args.stats:
        Path(args.stats).write_text(json.dumps(stats) + "\n")


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        run(args)
    except RuntimeError as e:
        print(f"bridge: error: {e}", file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
