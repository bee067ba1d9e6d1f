#!/usr/bin/env python3
"""An independent ROS 2 peer on Eclipse Cyclone DDS (the DDS of rmw_cyclonedds_cpp), for the
ROS 2 tests: it publishes sensor_msgs/JointState and tf2_msgs/TFMessage the way a dual-arm
ros2_kortex launch does (joint_state_broadcaster: reliable, volatile, depth 10; /tf_static
latched by robot_state_publisher) and reads every topic clearance-ros2 publishes. Two to four
arms: one prefix per arm (--prefixes), one topic for all or one per arm (--topics), every other
arm's base on tf (--bases, or --base2 for two arms).

The ROS 2 types are declared here from their .msg definitions, with the DDS names ROS 2 uses
(`pkg::msg::dds_::Type_`, topics `rt/...`) and XCDR1, what every ROS 2 RMW sends: nothing of
clearance is shared with it.

Commands (one JSON object per line on stdout for what it reads):
  play --csv FILE [--rate HZ] [--stamp-offset-ms MS] ...   publish rows of q1..q14 (and dq)
  script --script FILE                                      publish what a JSON script says
  listen --seconds S                                        print what clearance publishes
Both publish/listen modes may be combined with --listen-seconds to read meanwhile.
"""

import argparse
import json
import math
import sys
import threading
import time
import types
from dataclasses import dataclass, field, fields
from typing import List

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float32, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


def same_layout(base, typename):
    """A ROS type with the fields of `base` under another DDS type name (Duration is Time's
    layout, Point is Vector3's): declared once, so the two cannot drift apart."""

    def body(ns):
        ns["__annotations__"] = {f.name: f.type for f in fields(base)}
        ns.update({f.name: f.default for f in fields(base)})

    name = typename.split("::")[-1].rstrip("_")
    return dataclass(types.new_class(name, (IdlStruct,), {"typename": typename}, body))


Duration = same_layout(Time, "builtin_interfaces::msg::dds_::Duration_")


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: sequence[str] = field(default_factory=list)
    position: sequence[float64] = field(default_factory=list)
    velocity: sequence[float64] = field(default_factory=list)
    effort: sequence[float64] = field(default_factory=list)


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


Point = same_layout(Vector3, "geometry_msgs::msg::dds_::Point_")


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
class Float64(IdlStruct, typename="std_msgs::msg::dds_::Float64_"):
    data: float64 = 0.0


@dataclass
class KeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class DiagnosticStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: uint8 = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: Header = field(default_factory=Header)
    status: sequence[DiagnosticStatus] = field(default_factory=list)


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class ColorRGBA(IdlStruct, typename="std_msgs::msg::dds_::ColorRGBA_"):
    r: float32 = 0.0
    g: float32 = 0.0
    b: float32 = 0.0
    a: float32 = 0.0


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header = field(default_factory=Header)
    format: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class UVCoordinate(IdlStruct, typename="visualization_msgs::msg::dds_::UVCoordinate_"):
    u: float32 = 0.0
    v: float32 = 0.0


@dataclass
class MeshFile(IdlStruct, typename="visualization_msgs::msg::dds_::MeshFile_"):
    filename: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class Marker(IdlStruct, typename="visualization_msgs::msg::dds_::Marker_"):
    header: Header = field(default_factory=Header)
    ns: str = ""
    id: int32 = 0
    type: int32 = 0
    action: int32 = 0
    pose: Pose = field(default_factory=Pose)
    scale: Vector3 = field(default_factory=Vector3)
    color: ColorRGBA = field(default_factory=ColorRGBA)
    lifetime: Duration = field(default_factory=Duration)
    frame_locked: bool = False
    points: sequence[Point] = field(default_factory=list)
    colors: sequence[ColorRGBA] = field(default_factory=list)
    texture_resource: str = ""
    texture: CompressedImage = field(default_factory=CompressedImage)
    uv_coordinates: sequence[UVCoordinate] = field(default_factory=list)
    text: str = ""
    mesh_resource: str = ""
    mesh_file: MeshFile = field(default_factory=MeshFile)
    mesh_use_embedded_materials: bool = False


@dataclass
class MarkerArray(IdlStruct, typename="visualization_msgs::msg::dds_::MarkerArray_"):
    markers: sequence[Marker] = field(default_factory=list)


XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
# rclcpp's default profile (ros2_kortex's joint_state_broadcaster, clearance-ros2's writers).
def reliable(depth):
    """rclcpp's default profile with a history of `depth`."""
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        XCDR1,
    )


RELIABLE = reliable(10)
# The sensor-data profile (a best-effort JointState publisher).
BEST_EFFORT = Qos(
    Policy.Reliability.BestEffort,
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
    XCDR1,
)
LATCHED = Qos(
    Policy.Reliability.Reliable(duration(milliseconds=100)),
    Policy.Durability.TransientLocal,
    Policy.History.KeepLast(1),
    XCDR1,
)

READ_TOPICS = {
    "/clearance/status": DiagnosticArray,
    "/diagnostics": DiagnosticArray,
    "/clearance/axis_distance": Float64,
    "/clearance/surface_distance": Float64,
    "/clearance/velocity_scale": Float64,
    "/clearance/markers": MarkerArray,
}

JOINTS = [f"joint_{j}" for j in range(1, 8)]
out_lock = threading.Lock()


def emit(obj):
    obj["t"] = time.monotonic()
    with out_lock:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


def dds(name):
    return "rt" + name


def stamp_now(offset_ms=0.0):
    t = time.time_ns() + int(offset_ms * 1e6)
    return Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)


def quat_yaw(yaw):
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def summarise(topic, msg):
    if isinstance(msg, Float64):
        # JSON has no NaN: null (clearance publishes NaN when a decision has no distance).
        return {"topic": topic, "data": None if math.isnan(msg.data) else msg.data}
    if isinstance(msg, DiagnosticArray):
        return {
            "topic": topic,
            "status": [
                {
                    "level": s.level,
                    "name": s.name,
                    "message": s.message,
                    "hardware_id": s.hardware_id,
                    "values": {kv.key: kv.value for kv in s.values},
                }
                for s in msg.status
            ],
        }
    if isinstance(msg, MarkerArray):
        return {
            "topic": topic,
            "markers": [
                {
                    "frame": m.header.frame_id,
                    "ns": m.ns,
                    "id": m.id,
                    "type": m.type,
                    "action": m.action,
                    "points": [[p.x, p.y, p.z] for p in m.points],
                    "text": m.text,
                    "position": [m.pose.position.x, m.pose.position.y, m.pose.position.z],
                    "scale": [m.scale.x, m.scale.y, m.scale.z],
                }
                for m in msg.markers
            ],
        }
    return {"topic": topic}


def listen(dp, seconds, stop):
    readers = [
        (t, DataReader(dp, Topic(dp, dds(t), typ, qos=RELIABLE), qos=RELIABLE))
        for t, typ in READ_TOPICS.items()
    ]
    end = time.monotonic() + seconds
    while time.monotonic() < end and not stop.is_set():
        got = False
        for t, r in readers:
            for s in r.take(N=100):
                got = True
                emit(summarise(t, s))
        if not got:
            time.sleep(0.002)


class Publisher:
    def __init__(self, dp, topics, prefixes, joint_qos=RELIABLE):
        self.joint_qos = joint_qos
        self.writers = {t: self.joint_writer(dp, t) for t in topics}
        self.tf = DataWriter(dp, Topic(dp, dds("/tf"), TFMessage, qos=RELIABLE), qos=RELIABLE)
        self.tf_static = DataWriter(dp, Topic(dp, dds("/tf_static"), TFMessage, qos=LATCHED), qos=LATCHED)
        self.topics = topics
        self.prefixes = prefixes
        self.second = None
        self.dp = dp
        self.arm_topics = None

    def joint_writer(self, dp, topic):
        return DataWriter(dp, Topic(dp, dds(topic), JointState, qos=RELIABLE), qos=self.joint_qos)

    def bases(self, poses, static=True, offset_ms=0.0, frames=None):
        """world -> arm_1 base at the origin, world -> arm_K base at poses[K - 2] = (x, y, z,
        yaw) (one pose alone: arm 2's)."""
        if poses and not isinstance(poses[0], (list, tuple)):
            poses = [poses]
        if frames is None:
            frames = [f"arm_{k}_base_link" for k in range(1, len(poses) + 2)]
        st = stamp_now(offset_ms)
        transforms = [TransformStamped(header=Header(stamp=st, frame_id="world"), child_frame_id=frames[0])]
        for frame, (x, y, z, yaw) in zip(frames[1:], poses):
            transforms.append(
                TransformStamped(
                    header=Header(stamp=st, frame_id="world"),
                    child_frame_id=frame,
                    transform=Transform(translation=Vector3(x=x, y=y, z=z), rotation=quat_yaw(yaw)),
                )
            )
        (self.tf_static if static else self.tf).write(TFMessage(transforms=transforms))

    def second_writer(self):
        """A second JointState writer on the first topic (two drivers of one arm)."""
        if self.second is None:
            self.second = self.joint_writer(self.dp, self.topics[0])
            wait_for_readers(self.second)
        return self.second

    def joints(self, q, dq=None, offset_ms=0.0, names=None, position=None, velocity=None, topic_index=None, both_writers=False, without_arms=()):
        """Every arm's 7 joints (7 x the prefixes): on one topic, or each arm's on its own;
        `without_arms` (1-based) left out (that arm silent)."""
        st = stamp_now(offset_ms)
        arms = len(self.prefixes)
        keep = [i for i in range(7 * arms) if i // 7 + 1 not in without_arms]
        # Which topic carries each arm: --arm-topics, else all on one topic or each on its own.
        arm_topics = self.arm_topics or ([0] * arms if len(self.topics) == 1 else list(range(arms)))
        parts = [(t, [i for i in keep if arm_topics[i // 7] == k]) for k, t in enumerate(self.topics)]
        for k, (topic, idx) in enumerate(parts):
            if topic_index is not None and k != topic_index:
                continue
            if not idx:
                continue
            n = names if names is not None else [self.prefixes[i // 7] + JOINTS[i % 7] for i in idx]
            p = position if position is not None else [q[i] for i in idx]
            v = velocity if velocity is not None else ([dq[i] for i in idx] if dq is not None else [])
            msg = JointState(header=Header(stamp=st, frame_id=""), name=n, position=p, velocity=v)
            self.writers[topic].write(msg)
            if both_writers:
                self.second_writer().write(msg)


def wait_for_readers(writer, n=1, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if len(writer.get_matched_subscriptions()) >= n:
            return True
        time.sleep(0.01)
    return False


def play(pub, rows, rate, base2):
    pub.bases(base2)
    time.sleep(0.5)  # the latched tree reaches the reader before the first joints
    period = 1.0 / rate
    t0 = time.monotonic()
    for k, (q, dq) in enumerate(rows):
        due = t0 + k * period
        while True:
            now = time.monotonic()
            if now >= due:
                break
            time.sleep(min(due - now, 0.0005))
        pub.joints(q, dq)
    emit({"event": "played", "rows": len(rows)})


def read_csv(path):
    import csv

    rows = []
    with open(path) as f:
        r = csv.DictReader(l for l in f if not l.startswith("#"))
        for row in r:
            q = [float(row[f"r{a}_q{j}"]) for a in (1, 2) for j in range(1, 8)]
            dq = None
            if "r1_dq1" in row:
                dq = [float(row[f"r{a}_dq{j}"]) for a in (1, 2) for j in range(1, 8)]
            rows.append((q, dq))
    return rows


def run_script(pub, steps, dynamic_tf=None):
    """Steps: {"hold_s": S, "rate": HZ, "q": [...14], "dq": [...], "offset_ms": MS, "names": [...],
    "position": [...], "velocity": [...], "topic_index": K, "silent": true, "bases": [x,y,z,yaw],
    "bases_frames": [...], "two_writers": true, "tf_silent": true, "label": "..."}: each publishes
    at its rate for hold_s seconds ("nan" in position is NaN; two_writers: a second writer sends
    the same). With `dynamic_tf` (the base2 pose), the bases go on /tf (not latched) every tenth
    tick, as a tracker or a mobile base would publish them, except in a step with tf_silent."""
    tick = 0
    for step in steps:
        if "label" in step:
            emit({"event": "step", "label": step["label"]})
        if "bases" in step:
            pub.bases(step["bases"], frames=step.get("bases_frames"))
        rate = step.get("rate", 500.0)
        end = time.monotonic() + step.get("hold_s", 0.0)
        while time.monotonic() < end:
            if dynamic_tf is not None and tick % 10 == 0 and not step.get("tf_silent", False):
                pub.bases(dynamic_tf, static=False)
            tick += 1
            if not step.get("silent", False):
                q = step.get("q")
                if isinstance(q, str):
                    q = [float(v) for v in q.split(",")]
                position = step.get("position")
                if position is not None:
                    position = [float("nan") if v == "nan" else v for v in position]
                pub.joints(
                    q,
                    step.get("dq"),
                    offset_ms=step.get("offset_ms", 0.0),
                    names=step.get("names"),
                    position=position,
                    velocity=step.get("velocity"),
                    topic_index=step.get("topic_index"),
                    both_writers=step.get("two_writers", False),
                    without_arms=step.get("without_arms", ()),
                )
            time.sleep(1.0 / rate)
    emit({"event": "script done"})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["play", "script", "listen"])
    ap.add_argument("--csv")
    ap.add_argument("--script")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--topics", default="/joint_states")
    ap.add_argument("--prefixes", default="arm_1_,arm_2_")
    ap.add_argument("--base2", default="0.9,0,0,3.141592653589793")
    ap.add_argument("--arm-topics", default=None, help="the topic index (in --topics) of each arm, e.g. 0,0,1")
    ap.add_argument("--bases", default=None, help="arms 2..N's bases: x,y,z,yaw;x,y,z,yaw;... (overrides --base2)")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--listen-seconds", type=float, default=0.0)
    ap.add_argument("--wait-readers", type=int, default=1)
    ap.add_argument("--domain", type=int, default=None)
    ap.add_argument("--best-effort", action="store_true", help="JointState writers best effort (sensor data)")
    ap.add_argument("--depth", type=int, default=10, help="the JointState writers' keep-last history")
    ap.add_argument("--dynamic-tf", action="store_true", help="script: the bases on /tf, not /tf_static")
    a = ap.parse_args()

    dp = DomainParticipant(a.domain) if a.domain is not None else DomainParticipant()
    stop = threading.Event()
    listener = None
    if a.mode == "listen":
        listen(dp, a.seconds, stop)
        return
    if a.listen_seconds > 0:
        listener = threading.Thread(target=listen, args=(dp, a.listen_seconds, stop), daemon=True)
        listener.start()
    pub = Publisher(dp, a.topics.split(","), a.prefixes.split(","), BEST_EFFORT if a.best_effort else reliable(a.depth))
    if a.arm_topics:
        pub.arm_topics = [int(v) for v in a.arm_topics.split(",")]
    latched = [] if a.dynamic_tf else [pub.tf_static]
    for w in list(pub.writers.values()) + latched:
        if not wait_for_readers(w, a.wait_readers, timeout=60.0):
            emit({"event": "no reader", "timeout_s": 60})
    emit({"event": "matched"})
    base2 = [float(v) for v in a.base2.split(",")]
    if a.bases:
        base2 = [[float(v) for v in pose.split(",")] for pose in a.bases.split(";")]
    if a.mode == "play":
        play(pub, read_csv(a.csv), a.rate, base2)
    else:
        if not a.dynamic_tf:
            pub.bases(base2)
            time.sleep(0.5)
        with open(a.script) as f:
            run_script(pub, json.load(f), base2 if a.dynamic_tf else None)
    if listener is not None:
        listener.join()
    emit({"event": "done"})


if __name__ == "__main__":
    main()
