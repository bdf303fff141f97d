//! Writes a small MCAP file with the recorder's writer and reads it back
//! with the mcap crate: topics, schemas, encodings and message counts.

use poke_contract::*;
use poke_tools::mcap_log::McapLog;
use poke_tools::raw_image;
use poke_tools::JsonMessage;
use std::collections::BTreeMap;

fn temp_file(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join("poke-tools-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{}_{name}", std::process::id()))
}

#[test]
fn an_mcap_file_reads_back_with_its_topics_schemas_and_counts() {
    let path = temp_file("small.mcap");
    let mut log = McapLog::create(&path).unwrap();
    let states = log.channel::<JointState>(JOINT_STATE).unwrap();
    let poses = log.channel::<ObjectPoseEstimate>(OBJECT_POSE).unwrap();
    let images = log.image_channel(CAMERA_IMAGE).unwrap();
    let mut sent = Vec::new();
    for k in 0..100u64 {
        let mut s = JointState { stamp: Stamp { t_ns: k * TICK_NS, seq: k }, tick: k, n_joints: 7, ..Default::default() };
        s.position[3] = k as f64 * 1e-3 + 0.1;
        sent.push(s);
        log.write(&states.encode(&s)).unwrap();
    }
    for k in 0..3u64 {
        let p = ObjectPoseEstimate { stamp: Stamp { t_ns: k * 33 * TICK_NS, seq: k }, valid: 1, pose: [0.1, -0.05, 0.3], ..Default::default() };
        log.write(&poses.encode(&p)).unwrap();
    }
    let header = FrameHeader { stamp: Stamp { t_ns: 33 * TICK_NS, seq: 4 }, width: 4, height: 2, stride: 12, format: PixelFormat::Rgb8.code() };
    let pixels: Vec<u8> = (0..24).collect();
    log.write(&images.encode(&header, &pixels)).unwrap();
    let counts = log.finish().unwrap();
    assert_eq!(counts[JOINT_STATE], 100);

    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("the file has a summary");
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(stats.message_count, 104);
    let mut per_topic: BTreeMap<String, (u64, String, String, String)> = BTreeMap::new();
    for (id, ch) in &summary.channels {
        let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        per_topic.insert(ch.topic.clone(), (n, schema.name.clone(), schema.encoding.clone(), ch.message_encoding.clone()));
    }
    let expect = |n: u64, schema: &str| (n, schema.to_string(), "jsonschema".to_string(), "json".to_string());
    assert_eq!(per_topic[JOINT_STATE], expect(100, "poke.JointState"));
    assert_eq!(per_topic[OBJECT_POSE], expect(3, "poke.ObjectPoseEstimate"));
    assert_eq!(per_topic[CAMERA_IMAGE], expect(1, "foxglove.RawImage"));

    // The messages: JSON that the schema names, back to the same values.
    let mut states_back = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let schema: serde_json::Value = serde_json::from_slice(&m.channel.schema.as_ref().unwrap().data).unwrap();
        for key in v.as_object().unwrap().keys() {
            assert!(schema["properties"].get(key).is_some(), "{} has no schema for {key}", m.channel.topic);
        }
        match m.channel.topic.as_str() {
            JOINT_STATE => {
                let s = JointState::from_json(&v).unwrap();
                assert_eq!(m.log_time, s.stamp.t_ns);
                assert_eq!(m.sequence as u64, s.stamp.seq);
                states_back.push(s);
            }
            CAMERA_IMAGE => {
                assert_eq!(v["encoding"], "rgb8");
                assert_eq!(v["timestamp"]["nsec"], 33_000_000);
                let (h, p) = raw_image::from_json(&v, m.sequence as u64).unwrap();
                assert_eq!(h, header);
                assert_eq!(p, pixels);
            }
            _ => {}
        }
    }
    assert_eq!(states_back, sent);
    let _ = std::fs::remove_file(&path);
}
