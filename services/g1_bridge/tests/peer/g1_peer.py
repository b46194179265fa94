#!/usr/bin/env python3
"""Plays the Unitree G1 on loopback with the PyPI `cyclonedds` package (a real Cyclone DDS, like the robot).

Publishes `rt/lowstate` (unitree_hg::msg::dds_::LowState_) at a fixed rate with a valid CRC, subscribes `rt/lowcmd`
(LowCmd_), and checks every command on receipt: the writer's DDS type name (from the DCPSPublication built-in topic),
every field, and the CRC, recomputed here independently of the Rust code (zlib's reflected CRC-32 on bit-reversed
bytes, converted to CRC-32/MPEG-2). Writes one JSON line per received command to --log and a JSON summary to stdout.

Types are declared from shared/robots/g1/unitree_hg.idl (the same field names, types, order and array sizes), all
@final. The peer stops by itself after --duration seconds.
"""
import argparse
import json
import math
import struct
import sys
import threading
import time
import zlib
from dataclasses import dataclass

from cyclonedds._clayer import ddspy_take, ddspy_write
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
from cyclonedds.core import InstanceState, Policy, Qos, SampleState, ViewState
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import annotations as annotate
from cyclonedds.idl import types as t
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
@annotate.final
class MotorCmd_(IdlStruct, typename="unitree_hg.msg.dds_.MotorCmd_"):
    mode: t.uint8
    q: t.float32
    dq: t.float32
    tau: t.float32
    kp: t.float32
    kd: t.float32
    reserve: t.uint32


@dataclass
@annotate.final
class LowCmd_(IdlStruct, typename="unitree_hg.msg.dds_.LowCmd_"):
    mode_pr: t.uint8
    mode_machine: t.uint8
    motor_cmd: t.array[MotorCmd_, 35]
    reserve: t.array[t.uint32, 4]
    crc: t.uint32


@dataclass
@annotate.final
class IMUState_(IdlStruct, typename="unitree_hg.msg.dds_.IMUState_"):
    quaternion: t.array[t.float32, 4]
    gyroscope: t.array[t.float32, 3]
    accelerometer: t.array[t.float32, 3]
    rpy: t.array[t.float32, 3]
    temperature: t.int16


@dataclass
@annotate.final
class MotorState_(IdlStruct, typename="unitree_hg.msg.dds_.MotorState_"):
    mode: t.uint8
    q: t.float32
    dq: t.float32
    ddq: t.float32
    tau_est: t.float32
    temperature: t.array[t.int16, 2]
    vol: t.float32
    sensor: t.array[t.uint32, 2]
    motorstate: t.uint32
    reserve: t.array[t.uint32, 4]


@dataclass
@annotate.final
class LowState_(IdlStruct, typename="unitree_hg.msg.dds_.LowState_"):
    version: t.array[t.uint32, 2]
    mode_pr: t.uint8
    mode_machine: t.uint8
    tick: t.uint32
    imu_state: IMUState_
    motor_state: t.array[MotorState_, 35]
    wireless_remote: t.array[t.uint8, 40]
    reserve: t.array[t.uint32, 4]
    crc: t.uint32


# ---- CRC, independent of the Rust side --------------------------------------------------------------------------
_REV = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))


def crc32_mpeg2(data: bytes) -> int:
    # zlib computes the reflected CRC-32 (init and xorout 0xFFFFFFFF). Feeding it bit-reversed bytes and reversing
    # its (un-xored) result gives the non-reflected CRC with the same polynomial and init: CRC-32/MPEG-2.
    c = zlib.crc32(data.translate(_REV)) ^ 0xFFFFFFFF
    return int(f"{c:032b}"[::-1], 2)


def unitree_crc(image: bytes) -> int:
    body = image[:-4]
    n = len(body) // 4
    swapped = struct.pack(f">{n}I", *struct.unpack(f"<{n}I", body))
    return crc32_mpeg2(swapped)


# C struct images (what the CRC covers; formats from shared/robots/g1/unitree_hg_idl.md) and the XCDR1 payloads of
# the same fields (CDR aligns each primitive relative to the payload start and has no struct padding). Both list the
# fields in declaration order, so one value tuple packs into either.
LOWCMD_FMT = "<2B2x" + "B3x5fI" * 35 + "5I"
LOWSTATE_FMT = "<2I2B2xI" + "13fh2x" + "B3x4f2hf7I" * 35 + "40B5I"
LOWCMD_CDR = "<2B" + "Bx5fI" + "B3x5fI" * 34 + "5I"
LOWSTATE_CDR = "<2I2B2xI13fh" + "Bx4f2hf7I" + "B3x4f2hf7I" * 34 + "40B5I"
XCDR1_LE = b"\x00\x01\x00\x00"


def lowcmd_values(m: LowCmd_):
    vals = [m.mode_pr, m.mode_machine]
    for c in m.motor_cmd:
        vals += [c.mode, c.q, c.dq, c.tau, c.kp, c.kd, c.reserve]
    return vals + list(m.reserve) + [m.crc]


def lowstate_values(m: LowState_):
    i = m.imu_state
    vals = list(m.version) + [m.mode_pr, m.mode_machine, m.tick]
    vals += list(i.quaternion) + list(i.gyroscope) + list(i.accelerometer) + list(i.rpy) + [i.temperature]
    for s in m.motor_state:
        vals += [s.mode, s.q, s.dq, s.ddq, s.tau_est] + list(s.temperature) + [s.vol] + list(s.sensor)
        vals += [s.motorstate] + list(s.reserve)
    return vals + list(m.wireless_remote) + list(m.reserve) + [m.crc]


def zero_cmd():
    return LowCmd_(0, 0, [MotorCmd_(0, 0, 0, 0, 0, 0, 0) for _ in range(35)], [0] * 4, 0)


# ---- LowState content ---------------------------------------------------------------------------------------------
_MOTOR_BASE = []
for _j in range(35):
    _MOTOR_BASE.append([1 if _j < 29 else 0, 0.01 * _j - 0.1, -0.002 * _j, 0.5, 0.1 * _j - 1.0, 30 + _j, -(_j + 1),
                        48.5, 0xFFFFFFFF, _j, 0, _j, 0, 0xFFFFFFFF, 0])
LOWSTATE_TICK_INDEX = 4  # position of `tick` in the value tuple


def state_values(tick, mode_machine, buttons):
    """Deterministic, tick-dependent content: every field is non-trivial so a decoder that mixes fields fails.
    Returns the value tuple with a correct CRC in its last slot."""
    k = tick % 1000
    vals = [1, 0xFFFFFFFF, 0, mode_machine, tick & 0xFFFFFFFF]
    vals += [0.9 + 1e-5 * k, 0.01, -0.02, 0.03]  # quaternion w, x, y, z
    vals += [0.1, -0.2, 0.3 + 1e-4 * k]  # gyroscope
    vals += [0.05, -0.04, 9.81]  # accelerometer
    vals += [0.011, -0.022, 0.033, -7 + (k % 3)]  # rpy, temperature
    for base in _MOTOR_BASE:
        m = list(base)
        m[1] += 1e-6 * k
        m[14] = tick & 0xFFFFFFFF
        vals += m
    remote = [0] * 40
    remote[0], remote[1] = 0x55, 0x51
    remote[2], remote[3] = buttons & 0xFF, (buttons >> 8) & 0xFF
    vals += remote + [0, 1, 2, 3, 0]
    vals[-1] = unitree_crc(struct.pack(LOWSTATE_FMT, *vals))
    return vals


def state_from_values(v):
    """The same content as an IDL dataclass (only for the start-up self test against Cyclone's serializer)."""
    imu = IMUState_(v[5:9], v[9:12], v[12:15], v[15:18], v[18])
    motors, p = [], 19
    for _ in range(35):
        m = v[p:p + 15]
        motors.append(MotorState_(m[0], m[1], m[2], m[3], m[4], m[5:7], m[7], m[8:10], m[10], m[11:15]))
        p += 15
    return LowState_(v[0:2], v[2], v[3], v[4], imu, motors, v[p:p + 40], v[p + 40:p + 44], v[p + 44])


def self_test():
    """The raw struct codecs used at 500 Hz must equal Cyclone's own IDL serializer, and the CRC the vectors."""
    assert crc32_mpeg2(b"123456789") == 0x0376E6E7
    assert unitree_crc(struct.pack(LOWCMD_FMT, *lowcmd_values(zero_cmd()))) == 0xFE172F9F, "V1"
    assert unitree_crc(struct.pack(LOWSTATE_FMT, *([0] * 589))) == 0xD64BB04A, "V4"
    assert struct.calcsize(LOWCMD_FMT) == 1004 and struct.calcsize(LOWSTATE_FMT) == 2092
    assert struct.calcsize(LOWCMD_CDR) == 1000 and struct.calcsize(LOWSTATE_CDR) == 2088
    v = state_values(7, 5, 0x0220)
    ref = state_from_values(v).serialize()
    assert XCDR1_LE + struct.pack(LOWSTATE_CDR, *v) == ref[:2092], "raw LowState CDR differs from Cyclone's"
    c = zero_cmd()
    c.mode_machine = 5
    for j, mc in enumerate(c.motor_cmd):
        mc.mode, mc.q, mc.kp, mc.reserve = 1, 0.25 * j, 3.0, j
    c.reserve = [9, 8, 7, 6]
    ser = c.serialize()
    assert list(struct.unpack(LOWCMD_CDR, ser[4:1004])) == lowcmd_values(c), "raw LowCmd decode differs"


# ---- Command checks ----------------------------------------------------------------------------------------------
ANY = SampleState.Any | ViewState.Any | InstanceState.Any


def check_cmd(v, mode_machine):
    """v: LowCmd_ value tuple. Returns a list of problems."""
    errs = []
    if v[0] != 0:
        errs.append(f"mode_pr {v[0]}")
    if v[1] != mode_machine:
        errs.append(f"mode_machine {v[1]} != {mode_machine}")
    for j in range(35):
        mode, q, dq, tau, kp, kd, res = v[2 + 7 * j: 9 + 7 * j]
        vals = [q, dq, tau, kp, kd]
        if j >= 29:
            if mode != 0 or any(x != 0.0 for x in vals) or res != 0:
                errs.append(f"motor {j} beyond 29 not disabled")
        else:
            if mode != 1:
                errs.append(f"motor {j} mode {mode}")
            if not all(math.isfinite(x) for x in vals):
                errs.append(f"motor {j} non-finite")
            elif kp < 0 or kd < 0:
                errs.append(f"motor {j} negative gain")
    return errs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--domain", type=int, required=True)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--duration", type=float, default=5.0, help="total life, seconds")
    ap.add_argument("--discovery", type=float, default=1.5, help="seconds to wait before the first LowState")
    ap.add_argument("--mode-machine", type=int, default=5)
    ap.add_argument("--stop-lowstate-after", type=float, default=None,
                    help="stop publishing LowState this many seconds after the first one (keep listening)")
    ap.add_argument("--bad-crc-every", type=int, default=0, help="corrupt the CRC of every N-th LowState")
    ap.add_argument("--buttons", default="", help="comma list of 'start_s:end_s:bits' remote button schedules")
    ap.add_argument("--log", required=True, help="JSON lines, one per received LowCmd")
    args = ap.parse_args()
    self_test()

    schedules = []
    for part in filter(None, args.buttons.split(",")):
        a, b, bits = part.split(":")
        schedules.append((float(a), float(b), int(bits, 0)))

    dp = DomainParticipant(args.domain)
    qos_state = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1))
    qos_cmd = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(64))
    t_state = Topic(dp, "rt/lowstate", LowState_)
    t_cmd = Topic(dp, "rt/lowcmd", LowCmd_)
    writer = DataWriter(dp, t_state, qos=qos_state)

    lock = threading.Lock()
    records = []
    sent = {}  # tick -> send time (ns)
    summary = {"commands": 0, "crc_ok": 0, "crc_bad": 0, "field_errors": 0, "first_errors": [],
               "lowstate_sent": 0, "lowstate_bad_crc_sent": 0, "type_names": [], "latency_us": []}

    def drain():
        """Takes every pending command. Polled from the main loop: a Listener callback on Cyclone's thread
        deadlocks against the interpreter at shutdown."""
        ret = ddspy_take(reader._ref, ANY, 64)
        now = time.monotonic_ns()
        if isinstance(ret, int):
            return
        for data, info in ret:
            if not info.valid_data:
                continue  # writer state changes (no-writers) arrive as invalid samples
            errs = []
            if data[:2] != XCDR1_LE[:2]:
                errs.append(f"encapsulation {data[:4].hex()}")
            if len(data) < 1004:
                errs.append(f"length {len(data)}")
                data = data.ljust(1004, b"\0")
            v = struct.unpack(LOWCMD_CDR, data[4:1004])
            crc_ok = unitree_crc(struct.pack(LOWCMD_FMT, *v)) == v[-1]
            errs += check_cmd(v, args.mode_machine)
            kp = [v[6 + 7 * j] for j in range(29)]
            kd = [v[7 + 7 * j] for j in range(29)]
            q = [v[3 + 7 * j] for j in range(29)]
            dq = [v[4 + 7 * j] for j in range(29)]
            tau = [v[5 + 7 * j] for j in range(29)]
            damping = all(kp[j] == 0.0 and q[j] == 0.0 and dq[j] == 0.0 and tau[j] == 0.0 for j in range(29))
            reserve = v[-5:-1]
            with lock:
                summary["commands"] += 1
                summary["crc_ok" if crc_ok else "crc_bad"] += 1
                if errs:
                    summary["field_errors"] += 1
                    if len(summary["first_errors"]) < 5:
                        summary["first_errors"].append(errs[:3])
                tick = reserve[0]
                lat = None
                if tick in sent:
                    lat = (now - sent.pop(tick)) / 1000.0
                    summary["latency_us"].append(lat)
                records.append({"t": now, "src_t": info.source_timestamp, "tick": tick, "seq": reserve[1], "reserve": list(reserve), "crc_ok": crc_ok,
                                "errors": errs, "damping": damping, "kd": kd, "kp": kp, "q": q, "dq": dq, "tau": tau,
                                "lat_us": lat})

    reader = DataReader(dp, t_cmd, qos=qos_cmd)

    def wait_until(deadline_ns):
        while True:
            drain()
            now = time.monotonic_ns()
            if now >= deadline_ns:
                return
            time.sleep(min(0.0001, (deadline_ns - now) / 1e9))
    pubs = BuiltinDataReader(dp, BuiltinTopicDcpsPublication)

    t0 = time.monotonic()
    time.sleep(args.discovery)
    period_ns = int(1e9 / args.rate)
    start_ns = time.monotonic_ns()
    end = t0 + args.duration
    i = 0
    stopped_at = None
    while time.monotonic() < end:
        wait_until(start_ns + i * period_ns)
        since = (time.monotonic_ns() - start_ns) / 1e9
        if args.stop_lowstate_after is not None and since >= args.stop_lowstate_after:
            if stopped_at is None:
                stopped_at = time.monotonic_ns()
                summary["lowstate_stopped_at_realtime"] = time.time_ns()
            wait_until(time.monotonic_ns() + 2_000_000)
            continue
        buttons = 0
        for a, b, bits in schedules:
            if a <= since < b:
                buttons |= bits
        v = state_values(i, args.mode_machine, buttons)
        if args.bad_crc_every and i % args.bad_crc_every == args.bad_crc_every - 1:
            v[-1] ^= 0x1
            summary["lowstate_bad_crc_sent"] += 1
        with lock:
            sent[i & 0xFFFFFFFF] = time.monotonic_ns()
            if len(sent) > 4096:
                for k in sorted(sent)[:2048]:
                    del sent[k]
        ret = ddspy_write(writer._ref, XCDR1_LE + struct.pack(LOWSTATE_CDR, *v))
        if ret < 0:
            raise RuntimeError(f"write failed: {ret}")
        summary["lowstate_sent"] += 1
        i += 1
        if i % 250 == 0:
            for p in pubs.take(N=32):
                if p.topic_name == "rt/lowcmd" and p.type_name not in summary["type_names"]:
                    summary["type_names"].append(p.type_name)
    for p in pubs.take(N=32):
        if p.topic_name == "rt/lowcmd" and p.type_name not in summary["type_names"]:
            summary["type_names"].append(p.type_name)
    wait_until(time.monotonic_ns() + 50_000_000)
    with lock:
        summary["lowstate_stopped_at"] = stopped_at
        summary["state_start_ns"] = start_ns
        with open(args.log, "w") as f:
            for r in records:
                f.write(json.dumps(r) + "\n")
        print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    sys.exit(main())
