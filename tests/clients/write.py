"""Write one simulated run's sensor-frame scans and poses with the libraries robots and their
tools use, for tests/clients.rs: ROS 1 and ROS 2 (MCAP) bags by rosbags, an MCAP by
mcap-ros2-support, and per-scan PCD (pypcd4), LAS (laspy) and PLY (plyfile) files.

    python write.py SIM_DIR OUT_DIR [bags]

With `bags`, only the two rosbags bags are written (the large-bag memory measurement).

SIM_DIR holds `simulate --scans --scan-format npy` output: scans/scan_NNNNN.npy (organized,
rows x columns x 3, a beam without return at the origin) and poses.tum (the sensor's pose of
each scan). Every scan is stamped 1,000 s + its TUM time.
"""

import sys
from pathlib import Path

import numpy as np

sim, out = Path(sys.argv[1]), Path(sys.argv[2])
only_bags = sys.argv[3:] == ["bags"]
out.mkdir(parents=True, exist_ok=True)
T0 = 1000.0
scans = [np.load(p) for p in sorted((sim / "scans").glob("scan_*.npy"))]
poses = [list(map(float, l.split())) for l in (sim / "poses.tum").read_text().splitlines() if l and not l.startswith("#")]
assert len(scans) == len(poses)


def stamp(t):
    t += T0
    sec = int(t)
    return sec, int(round((t - sec) * 1e9))


# Per-scan files named by their time, returns only (an unorganized cloud drops no-return beams).
for sub in ["pcd", "las", "ply"]:
    (out / sub).mkdir(exist_ok=True)
with open(out / "poses.tum", "w") as f:
    for p in poses:
        f.write(" ".join([repr(p[0] + T0)] + [repr(v) for v in p[1:]]) + "\n")
import laspy
import plyfile
import pypcd4

for s, p in zip(scans, poses) if not only_bags else []:
    pts = s.reshape(-1, 3)
    pts = pts[np.any(pts != 0, axis=1)].astype(np.float32)
    name = f"{p[0] + T0:.6f}"
    pypcd4.PointCloud.from_xyz_points(pts).save(out / "pcd" / f"{name}.pcd")
    header = laspy.LasHeader(point_format=1, version="1.4")
    header.scales = np.array([1e-6, 1e-6, 1e-6])
    header.offsets = np.array([0.0, 0.0, 0.0])
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts[:, 0].astype(np.float64), pts[:, 1].astype(np.float64), pts[:, 2].astype(np.float64)
    las.gps_time = np.full(len(pts), p[0] + T0)
    las.write(out / "las" / f"{name}.las")
    vertex = np.array([tuple(v) for v in pts], dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    plyfile.PlyData([plyfile.PlyElement.describe(vertex, "vertex")]).write(str(out / "ply" / f"{name}.ply"))

# Bags: the organized cloud on /ouster/points (x, y, z float32 and an intensity between), the
# sensor's pose on /pose (PoseStamped), on /odom (Odometry) and on /tf (map -> os_sensor).
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.typesys import Stores, get_typestore


def messages(ts):
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    PointField, PointCloud2 = T["sensor_msgs/msg/PointField"], T["sensor_msgs/msg/PointCloud2"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    PoseStamped, Odometry = T["geometry_msgs/msg/PoseStamped"], T["nav_msgs/msg/Odometry"]
    PoseWithCov, Twist, TwistWithCov = T["geometry_msgs/msg/PoseWithCovariance"], T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistWithCovariance"]
    Vector3, Transform, TransformStamped, TFMessage = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/TransformStamped"], T["tf2_msgs/msg/TFMessage"]
    ros1 = "seq" in [f[0] for f in Header.__dataclass_fields__.items()]
    for s, p in zip(scans, poses):
        sec, ns = stamp(p[0])

        def header(frame):
            t = Time(sec=sec, nanosec=ns)
            return Header(seq=0, stamp=t, frame_id=frame) if ros1 else Header(stamp=t, frame_id=frame)

        rows, cols, _ = s.shape
        data = np.zeros((rows, cols, 4), dtype=np.float32)
        data[:, :, 0], data[:, :, 1], data[:, :, 3] = s[:, :, 0], s[:, :, 1], s[:, :, 2]
        data[:, :, 2] = 7.5
        fields = [PointField(name=n, offset=o, datatype=7, count=1) for n, o in [("x", 0), ("y", 4), ("intensity", 8), ("z", 12)]]
        cloud = PointCloud2(header=header("os_sensor"), height=rows, width=cols, fields=fields, is_bigendian=False,
                            point_step=16, row_step=16 * cols, data=data.reshape(-1).view(np.uint8), is_dense=False)
        pose = Pose(position=Point(x=p[1], y=p[2], z=p[3]), orientation=Quat(x=p[4], y=p[5], z=p[6], w=p[7]))
        ps = PoseStamped(header=header("map"), pose=pose)
        odom = Odometry(header=header("map"), child_frame_id="os_sensor",
                        pose=PoseWithCov(pose=pose, covariance=np.zeros(36)),
                        twist=TwistWithCov(twist=Twist(linear=Vector3(x=0, y=0, z=0), angular=Vector3(x=0, y=0, z=0)), covariance=np.zeros(36)))
        tf = TFMessage(transforms=[TransformStamped(header=header("map"), child_frame_id="os_sensor",
                                                    transform=Transform(translation=Vector3(x=p[1], y=p[2], z=p[3]), rotation=pose.orientation))])
        t_ns = sec * 1_000_000_000 + ns
        yield t_ns, [("/ouster/points", cloud), ("/pose", ps), ("/odom", odom), ("/tf", tf)]


for ros1 in [True, False]:
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        from rosbags.typesys import get_types_from_msg

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    path = out / ("run.bag" if ros1 else "run2")
    w = Writer1(path) if ros1 else Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP)
    with w:
        conns = {}
        for t_ns, msgs in messages(ts):
            for topic, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msg.__msgtype__, typestore=ts)
                raw = ts.serialize_ros1(msg, msg.__msgtype__) if ros1 else ts.serialize_cdr(msg, msg.__msgtype__)
                w.write(conns[topic], t_ns, raw)

# MCAP through mcap-ros2-support (its own CDR encoder, from the message definitions).
from mcap_ros2.writer import Writer as McapWriter


def plain(v):
    """A rosbags message as the dicts and lists mcap-ros2-support encodes."""
    if hasattr(v, "__dataclass_fields__"):
        return {k: plain(getattr(v, k)) for k in v.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(v, np.ndarray):
        return v.tobytes() if v.dtype == np.uint8 else v.tolist()
    if isinstance(v, list):
        return [plain(x) for x in v]
    return v


ts = get_typestore(Stores.ROS2_HUMBLE)
if only_bags:
    sys.exit(0)
with open(out / "support.mcap", "wb") as f:
    w = McapWriter(f)
    schemas = {}
    for t_ns, msgs in messages(ts):
        for topic, msg in msgs[:2]:
            name = msg.__msgtype__.replace("/msg/", "/")
            if name not in schemas:
                schemas[name] = w.register_msgdef(name, ts.generate_msgdef(msg.__msgtype__, ros_version=2)[0])
            w.write_message(topic, schemas[name], plain(msg), log_time=t_ns, publish_time=t_ns)
    w.finish()
