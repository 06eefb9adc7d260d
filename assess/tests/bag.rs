//! Bags (SPEC §12.6): a ROS 1 bag and an MCAP written here read back as topics and messages; the
//! transform tree composes a chain. Files written by rosbags and mcap-ros2-support are
//! tests/clients.rs's.

use sylva_assess::bag::wire::{self, Wire, encode};
use sylva_assess::bag::{Bag, tf::TfTree};

fn pose_msg(wire: Wire, t: f64, x: f64) -> Vec<u8> {
    let mut w = encode::Writer::new(wire);
    w.header(t, "map");
    w.pose([x, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]);
    w.buf
}

pub fn mcap_file(path: &std::path::Path, msgs: &[(&str, &str, u64, Vec<u8>)]) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
    let mut channels = std::collections::BTreeMap::new();
    for (topic, kind, t, data) in msgs {
        let id = *channels.entry(topic.to_string()).or_insert_with(|| {
            let s = w.add_schema(kind, "ros2msg", b"").unwrap();
            w.add_channel(s, topic, "cdr", &Default::default()).unwrap()
        });
        let h = mcap::records::MessageHeader { channel_id: id, sequence: 0, log_time: *t, publish_time: *t };
        w.write_to_known_channel(&h, data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn bags_of_both_ros_versions_list_their_topics_and_stream_their_messages() {
    let dir = std::env::temp_dir().join(format!("sylva-bag-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pts = [[1.0f32, 0.0, 0.5], [2.0, 1.0, 0.0]];
    for (ext, wire) in [("bag", Wire::Ros1), ("mcap", Wire::Cdr)] {
        let (cloud, pose) = if wire == Wire::Ros1 {
            ("sensor_msgs/PointCloud2", "geometry_msgs/PoseStamped")
        } else {
            ("sensor_msgs/msg/PointCloud2", "geometry_msgs/msg/PoseStamped")
        };
        let msgs = vec![
            ("/pose", pose, 1_000_000_000, pose_msg(wire, 1.0, 0.0)),
            ("/points", cloud, 1_500_000_000, encode::cloud(wire, 1.5, "lidar", 1, &pts)),
            ("/pose", pose, 2_000_000_000, pose_msg(wire, 2.0, 4.0)),
        ];
        let path = dir.join(format!("b.{ext}"));
        if wire == Wire::Ros1 {
            std::fs::write(&path, encode::ros1_bag(&msgs)).unwrap();
        } else {
            mcap_file(&path, &msgs);
        }
        let bag = Bag::open(&path).unwrap();
        let topics = bag.topics().unwrap();
        let summary: Vec<(String, String, u64)> =
            topics.iter().map(|t| (t.name.clone(), t.short_kind(), t.count)).collect();
        assert_eq!(
            summary,
            vec![
                ("/points".into(), "sensor_msgs/PointCloud2".into(), 1),
                ("/pose".into(), "geometry_msgs/PoseStamped".into(), 2)
            ],
            "{ext}"
        );
        let mut seen = Vec::new();
        bag.each(&["/pose", "/points"], &mut |m| {
            seen.push((m.topic.to_string(), m.log_time));
            if m.topic == "/points" {
                let (h, c) = wire::point_cloud2(m.data, m.wire).unwrap();
                assert_eq!((h.stamp, h.frame_id.as_str(), c.points.clone()), (1.5, "lidar", pts.to_vec()));
            }
            Ok(())
        })
        .unwrap();
        assert_eq!(
            seen,
            vec![("/pose".into(), 1.0), ("/points".into(), 1.5), ("/pose".into(), 2.0)],
            "{ext}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_transform_tree_composes_static_and_interpolated_links() {
    use sylva_assess::bag::wire::{Header, Transform};
    use sylva_assess::trajectory::Pose;
    let at = |t: f64, parent: &str, child: &str, x: f64| Transform {
        header: Header { stamp: t, frame_id: parent.into() },
        child: child.into(),
        pose: Pose { t: glamx::DVec3::new(x, 0.0, 0.0), q: glamx::DQuat::IDENTITY },
    };
    let mut tree = TfTree::default();
    tree.add(at(0.0, "map", "base", 0.0), false);
    tree.add(at(2.0, "map", "base", 10.0), false);
    tree.add(at(0.0, "base", "lidar", 0.5), true);
    tree.finish();
    // base at t = 1 is halfway (x = 5), the lidar 0.5 m ahead of it.
    let p = tree.pose("map", "lidar", 1.0, 1.5).unwrap().unwrap();
    assert!((p.t.x - 5.5).abs() < 1e-12);
    assert_eq!(tree.pose("map", "lidar", 1.0, 0.5).unwrap(), None, "no transform within 0.5 s");
    let e = tree.pose("odom", "lidar", 1.0, 1.5).unwrap_err();
    assert!(e.contains("stops at `map`"), "{e}");
}
