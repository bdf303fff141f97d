//! System tests of the tools wired into the launcher: `poke run --record`
//! writes an MCAP file that the mcap crate reads back with every topic, its
//! schema and its messages; `poke status` reports a running set.

mod common;

use common::*;
use poke_contract::*;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

/// `poke run` with `args` in `domain`; returns its status, stdout and stderr.
fn poke(domain: &Domain, args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let out = Command::new(bin("poke"))
        .args(args)
        .args(["--domain", domain.name()])
        .env("POKE_DATA", data_dir())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (out.status, String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// A 3 s lockstep run recorded with camera frames: the file has every
/// topic of the set with its schema, messages on each (the poke status
/// aside: `poke run` pokes nothing), frames as `foxglove.RawImage`; the
/// recorder was stopped before the set and left nothing in the domain.
#[test]
fn a_recorded_run_reads_back_with_every_topic_and_schema() {
    let domain = unique_domain("record");
    let file = log_dir(&domain).join("run.mcap");
    let _ = std::fs::remove_file(&file);
    let (status, stdout, stderr) =
        poke(&domain, &["run", "--duration", "3", "--record", file.to_str().unwrap(), "--record-camera-hz", "10"]);
    assert!(status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("poke: poke_recorder exited with status 0"), "the recorder did not stop cleanly:\n{stdout}\n{stderr}");
    assert!(stdout.contains("no shared-memory leftovers"), "{stdout}");
    assert!(stderr.contains(poke_tools::recorder::READY_LINE), "{stderr}");

    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("the file was closed with a summary");
    let stats = summary.stats.as_ref().expect("statistics");
    let mut topics: BTreeMap<String, (u64, String, String)> = BTreeMap::new();
    for (id, ch) in &summary.channels {
        let schema = ch.schema.as_ref().unwrap_or_else(|| panic!("{} has no schema", ch.topic));
        assert!(!schema.data.is_empty(), "{}: empty schema", ch.topic);
        let n = stats.channel_message_counts.get(id).copied().unwrap_or(0);
        topics.insert(ch.topic.clone(), (n, schema.name.clone(), schema.encoding.clone()));
    }
    println!("{topics:?}");
    let with_messages =
        [JOINT_STATE, JOINT_COMMAND, CONTROLLER_STATUS, OBJECT_POSE, PUSHER_ESTIMATE, FRAME_DONE, HEARTBEAT, CAMERA_IMAGE];
    for t in with_messages.iter().chain([&POKE_STATUS]) {
        let (_, schema, encoding) = topics.get(*t).unwrap_or_else(|| panic!("no channel {t} in {topics:?}"));
        assert_eq!(encoding, "jsonschema", "{t}");
        assert!(!schema.is_empty(), "{t}");
    }
    for t in with_messages {
        assert!(topics[t].0 > 0, "no messages on {t}: {topics:?}");
    }
    assert_eq!(topics[CAMERA_IMAGE].1, "foxglove.RawImage");
    // 3 s of robot time at 1 kHz: the recorder saw most joint states.
    assert!(topics[JOINT_STATE].0 > 1000, "{topics:?}");

    // The frames decode as RawImage JSON with their pixels.
    let mut frames = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == CAMERA_IMAGE {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let (h, pixels) = poke_tools::raw_image::from_json(&v, m.sequence as u64).unwrap();
            assert!(h.width > 0 && h.height > 0 && pixels.len() >= (h.height * h.stride) as usize, "{h:?}");
            frames += 1;
        }
    }
    assert_eq!(frames, topics[CAMERA_IMAGE].0);
    assert!(leftovers(&domain).is_empty(), "leftovers: {:?}", leftovers(&domain));
}

/// `poke status` against a running `poke run`: the set's nodes, the four
/// processes' heartbeats and the topic rates.
#[test]
fn poke_status_reports_a_running_set() {
    let domain = unique_domain("status");
    let mut run = Command::new(bin("poke"))
        .args(["run", "--duration", "0", "--domain", domain.name()])
        .env("POKE_DATA", data_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(log_dir(&domain).join("poke.stderr")).unwrap())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(run.stdout.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        assert!(stdout.read_line(&mut line).unwrap() > 0, "poke run ended before its set was ready");
        if line.contains("processes ready") {
            break;
        }
    }
    // Keep reading stdout, so the launcher never blocks on a full pipe.
    let drain = std::thread::spawn(move || std::io::read_to_string(stdout).unwrap_or_default());
    let (status, out, err) = poke(&domain, &["status", "--window-ms", "1500"]);
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    let run_status = run.wait().unwrap();
    let rest = drain.join().unwrap();
    assert!(status.success(), "{out}\n{err}");
    println!("{out}");
    for p in ["hardware", "rt_control", "perception", "learner"] {
        assert!(out.lines().any(|l| l.trim_start().starts_with(p) && l.contains("Ready")), "no Ready heartbeat of {p}:\n{out}");
    }
    assert!(!out.contains("FROZEN"), "{out}");
    assert!(out.contains(JOINT_STATE), "{out}");
    assert!(run_status.success(), "{rest}");
}
