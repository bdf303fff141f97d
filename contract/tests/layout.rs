//! CONTRACT.md cannot drift from the code: its type-name table, its
//! per-message layout tables, its quality-of-service tables and its timing
//! table are parsed here and checked against the Rust types (`size_of`,
//! `align_of`, `offset_of!`, the iceoryx2 type names), against the services
//! as iceoryx2 actually creates them, and against the contract's constants.

use core::mem::{align_of, offset_of, size_of, MaybeUninit};
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::port_factory::PortFactory;
use iceoryx2::service::static_config::message_type_details::{MessageTypeDetails, TypeVariant};
use poke_contract::*;
use std::collections::BTreeMap;

fn contract() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/CONTRACT.md")).expect("CONTRACT.md")
}

/// The cells of a markdown table row, trimmed, without backticks.
fn cells(line: &str) -> Vec<String> {
    let inner = line.trim().trim_start_matches('|').trim_end_matches('|');
    inner.split('|').map(|c| c.trim().replace('`', "")).collect()
}

/// The body rows of the first table whose header row starts with `header`
/// (e.g. "| offset |") after the first line that starts with `anchor`.
fn table(doc: &str, anchor: &str, header: &str) -> Vec<Vec<String>> {
    let mut lines = doc.lines().skip_while(|l| !l.starts_with(anchor));
    assert!(lines.next().is_some(), "CONTRACT.md has no line starting with {anchor:?}");
    let mut lines = lines.skip_while(|l| !l.starts_with(header));
    assert!(lines.next().is_some(), "CONTRACT.md: no table {header:?} after {anchor:?}");
    lines.next(); // the |---| row
    lines.take_while(|l| l.starts_with('|')).map(cells).collect()
}

fn number(cell: &str) -> usize {
    cell.replace('_', "").parse().unwrap_or_else(|_| panic!("not a number: {cell:?}"))
}

fn yes_no(cell: &str) -> bool {
    match cell {
        "yes" => true,
        "no" => false,
        _ => panic!("not yes/no: {cell:?}"),
    }
}

struct Field {
    name: &'static str,
    offset: usize,
    size: usize,
    ty: String,
}

struct Type {
    rust: &'static str,
    wire: &'static str,
    size: usize,
    align: usize,
    fields: Vec<Field>,
}

fn pointee_size<T>(_: *const T) -> usize {
    size_of::<T>()
}

/// The contract's notation of a field type: Rust's, without module paths.
fn pointee_type<T>(_: *const T) -> String {
    core::any::type_name::<T>().replace("poke_contract::messages::", "")
}

fn wire_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: reading a type's name has no precondition; the trait's safety
    // contract is about the layout the name promises, which this test checks.
    unsafe { <T as ZeroCopySend>::type_name() }
}

macro_rules! types {
    ($($t:ident { $($f:ident),+ $(,)? })+) => {
        vec![$({
            let u = MaybeUninit::<$t>::uninit();
            let p = u.as_ptr();
            Type {
                rust: stringify!($t),
                wire: wire_name::<$t>(),
                size: size_of::<$t>(),
                align: align_of::<$t>(),
                fields: vec![$(Field {
                    name: stringify!($f),
                    offset: offset_of!($t, $f),
                    // SAFETY: addr_of! takes the field's address without reading it.
                    size: pointee_size(unsafe { core::ptr::addr_of!((*p).$f) }),
                    ty: pointee_type(unsafe { core::ptr::addr_of!((*p).$f) }),
                }),+],
            }
        }),+]
    };
}

fn all_types() -> Vec<Type> {
    types! {
        Stamp { t_ns, seq }
        JointState { stamp, tick, n_joints, flags, position, velocity, rejected_commands }
        JointCommand { stamp, tick, n_joints, mode, value }
        PusherGoal { goal_id, kind, tool, n_points, reserved, speed, points, axis }
        GoalReply { goal_id, accepted, reason, index, reserved, value, limit }
        PokeRequest { poke_id, tool, reserved, start, direction, push_length, speed, push_height, approach_height, n_via, reserved2, via }
        PokeReply { poke_id, accepted, reason, value, limit }
        PokeStatus { stamp, poke_id, phase, reason, push_start_ns, push_end_ns, pusher }
        PokeCut { poke_id }
        ControllerStatus {
            stamp, tick, mode, goal_state, goal_id, faults, tool, pusher_nominal, pusher_target, position_error,
            axis_error, cycles, overruns, max_wakeup_latency_ns, dropped_log_records, vision_offset, vision_active, reserved
        }
        GroundTruth { stamp, tick, object_pose, object_velocity, object_z, pusher, in_contact, resets }
        SimReset { request_id, object_pose }
        SimResetReply { request_id, accepted, reserved, tick }
        StepPermit { stamp, until_tick }
        Heartbeat { stamp, process, pid, state, n_counters, robot_time_ns, counters, detail }
        TimingStatistics {
            stamp, process, n_measures, sched_policy, sched_priority, cycles, late_cycles, overruns, dropped_samples,
            count, p50_ns, p99_ns, p999_ns, max_ns
        }
        FrameHeader { stamp, width, height, stride, format }
        FrameDone { stamp, frame_seq, accepted, reserved }
        ObjectPoseEstimate { stamp, valid, markers_found, pose, pose_std, velocity, confidence }
        PusherEstimate { stamp, valid, marker_found, tool, reserved, position, position_std, vision_weight, height_parallax }
    }
}

#[test]
fn type_names_are_versioned_and_listed() {
    let doc = contract();
    let rows = table(&doc, "## Type names and versions", "| type |");
    let types = all_types();
    let listed: BTreeMap<&str, &Vec<String>> = rows.iter().map(|r| (r[0].as_str(), r)).collect();
    assert_eq!(listed.len(), rows.len(), "a type is listed twice");
    for t in &types {
        let row = listed.get(t.rust).unwrap_or_else(|| panic!("{} is missing from the type-name table", t.rust));
        assert_eq!(t.wire, format!("{TYPE_NAME_PREFIX}{}", t.rust), "type name of {}", t.rust);
        assert_eq!(row[1], t.wire, "type name of {} in CONTRACT.md", t.rust);
        assert_eq!(number(&row[2]), t.size, "size of {}", t.rust);
        assert_eq!(number(&row[3]), t.align, "alignment of {}", t.rust);
    }
    assert_eq!(listed.len(), types.len(), "CONTRACT.md lists a type the code does not have");
    assert_eq!(TYPE_NAME_PREFIX, format!("poke.v{CONTRACT_VERSION}."));
    let version = table(&doc, "## Type names and versions", "| constant |");
    assert_eq!(version, vec![vec!["CONTRACT_VERSION".to_string(), CONTRACT_VERSION.to_string()]]);
}

#[test]
fn every_field_has_its_documented_offset_size_and_type_and_no_padding_is_hidden() {
    let doc = contract();
    for t in all_types() {
        let rows = table(&doc, &format!("### `{}`", t.rust), "| offset |");
        let doc_fields: Vec<String> = rows.iter().map(|r| r[2].clone()).collect();
        let code_fields: Vec<String> = t.fields.iter().map(|f| f.name.to_string()).collect();
        assert_eq!(doc_fields, code_fields, "fields of {} in CONTRACT.md", t.rust);
        let mut end = 0;
        for (row, f) in rows.iter().zip(&t.fields) {
            assert_eq!(number(&row[0]), f.offset, "offset of {}.{}", t.rust, f.name);
            assert_eq!(number(&row[1]), f.size, "size of {}.{}", t.rust, f.name);
            assert_eq!(row[3], f.ty, "type of {}.{}", t.rust, f.name);
            assert_eq!(f.offset, end, "{}.{} follows implicit padding: name it as a reserved field", t.rust, f.name);
            end = f.offset + f.size;
        }
        assert_eq!(end, t.size, "{} has implicit padding at its end", t.rust);
    }
}

#[test]
fn timing_rules_in_the_document_are_the_constants() {
    let rows = table(&contract(), "## Timing rules", "| constant |");
    let doc: BTreeMap<String, u64> = rows.iter().map(|r| (r[0].clone(), number(&r[1]) as u64)).collect();
    let code: BTreeMap<String, u64> = timing::ALL.iter().map(|&(n, v)| (n.to_string(), v)).collect();
    assert_eq!(doc, code);
}

fn type_detail_name(d: &iceoryx2::service::static_config::message_type_details::TypeDetail) -> String {
    d.type_name().to_string()
}

/// The payload's and user header's type names of a service's messages.
fn payload_and_header(d: &MessageTypeDetails) -> (String, String) {
    (type_detail_name(&d.payload), type_detail_name(&d.user_header))
}

/// A domain of its own for the services this test creates; released at the end.
struct TestDomain(Domain);

impl Drop for TestDomain {
    fn drop(&mut self) {
        release_domain(&self.0);
    }
}

#[test]
fn every_service_is_created_with_its_documented_settings() {
    let doc = contract();
    let domain = TestDomain(Domain::new(&format!("layout_test_{}", std::process::id())).unwrap());
    let node = create_node(&domain.0, "layout_test").unwrap();

    let topics = table(&doc, "### Publish-subscribe", "| service |");
    let mut seen = Vec::new();
    for r in &topics {
        let name = r[0].as_str();
        seen.push(name.to_string());
        macro_rules! config {
            ($open:ident) => {
                *$open(&node).unwrap().static_config()
            };
        }
        let cfg = match name {
            JOINT_STATE => config!(joint_state),
            JOINT_COMMAND => config!(joint_command),
            POKE_STATUS => config!(poke_status),
            POKE_CUT => config!(poke_cut),
            CONTROLLER_STATUS => config!(controller_status),
            GROUND_TRUTH => config!(ground_truth),
            SIM_STEP_PERMIT => config!(sim_step_permit),
            HEARTBEAT => config!(heartbeat),
            TIMING_STATISTICS => config!(timing_statistics),
            CAMERA_IMAGE => config!(camera_image),
            OBJECT_POSE => config!(object_pose),
            PUSHER_ESTIMATE => config!(pusher_estimate),
            DEMONSTRATOR_ESTIMATE => config!(demonstrator_estimate),
            FRAME_DONE => config!(frame_done),
            other => panic!("CONTRACT.md lists an unknown topic {other:?}"),
        };
        let details = *cfg.message_type_details();
        let (payload, header) = payload_and_header(&details);
        assert_eq!(payload, r[1], "{name}: payload type name");
        assert_eq!(header, r[2], "{name}: user header type name");
        let dynamic = details.payload.variant() == TypeVariant::Dynamic;
        assert_eq!(dynamic, name == CAMERA_IMAGE, "{name}: only the camera payload is a slice");
        assert_eq!(number(&r[3]), cfg.subscriber_max_buffer_size(), "{name}: subscriber buffer");
        assert_eq!(number(&r[4]), cfg.history_size(), "{name}: history");
        assert_eq!(number(&r[5]), cfg.max_publishers(), "{name}: max publishers");
        assert_eq!(number(&r[6]), cfg.max_subscribers(), "{name}: max subscribers");
        assert_eq!(number(&r[7]), cfg.max_nodes(), "{name}: max nodes");
        assert_eq!(number(&r[8]), cfg.subscriber_max_borrowed_samples(), "{name}: borrowed samples");
        assert_eq!(yes_no(&r[9]), cfg.has_safe_overflow(), "{name}: safe overflow");
    }

    let events = table(&doc, "### Events", "| service |");
    for r in &events {
        let name = r[0].as_str();
        seen.push(name.to_string());
        let s = match name {
            JOINT_STATE_READY => joint_state_ready(&node),
            JOINT_COMMAND_READY => joint_command_ready(&node),
            CONTROLLER_STATUS_READY => controller_status_ready(&node),
            SIM_STEP_PERMIT_READY => sim_step_permit_ready(&node),
            CAMERA_IMAGE_READY => camera_image_ready(&node),
            FRAME_DONE_READY => frame_done_ready(&node),
            other => panic!("CONTRACT.md lists an unknown event {other:?}"),
        }
        .unwrap();
        let c = s.static_config();
        assert_eq!(number(&r[1]), c.max_listeners(), "{name}: max listeners");
        assert_eq!(number(&r[2]), c.max_notifiers(), "{name}: max notifiers");
        assert_eq!(number(&r[3]), c.max_nodes(), "{name}: max nodes");
        assert_eq!(number(&r[4]), c.event_id_max_value(), "{name}: event id max value");
        assert_eq!(r[5], "none", "{name}: deadline in CONTRACT.md");
        assert_eq!(c.deadline(), None, "{name}: deadline");
        assert_eq!(r[6], "none", "{name}: notifier events in CONTRACT.md");
        assert!(c.notifier_created_event().is_none() && c.notifier_dropped_event().is_none() && c.notifier_dead_event().is_none());
    }

    let rr = table(&doc, "### Request-response", "| service |");
    for r in &rr {
        let name = r[0].as_str();
        seen.push(name.to_string());
        let c = match name {
            PUSHER_GOAL => *pusher_goal(&node).unwrap().static_config(),
            POKE => *poke(&node).unwrap().static_config(),
            SIM_RESET => *sim_reset(&node).unwrap().static_config(),
            other => panic!("CONTRACT.md lists an unknown request-response service {other:?}"),
        };
        let unit = "()".to_string();
        assert_eq!(payload_and_header(c.request_message_type_details()), (r[1].clone(), unit.clone()), "{name}: request type");
        assert_eq!(payload_and_header(c.response_message_type_details()), (r[2].clone(), unit), "{name}: response type");
        assert_eq!(number(&r[3]), c.max_servers(), "{name}: max servers");
        assert_eq!(number(&r[4]), c.max_clients(), "{name}: max clients");
        assert_eq!(number(&r[5]), c.max_nodes(), "{name}: max nodes");
        assert_eq!(number(&r[6]), c.max_active_requests_per_client(), "{name}: active requests per client");
        assert_eq!(number(&r[7]), c.max_response_buffer_size(), "{name}: response buffer");
        assert_eq!(number(&r[8]), c.max_loaned_requests(), "{name}: loaned requests");
        assert_eq!(number(&r[9]), c.max_borrowed_responses_per_pending_response(), "{name}: borrowed responses");
        assert_eq!(yes_no(&r[10]), c.has_safe_overflow_for_requests(), "{name}: safe overflow (requests)");
        assert_eq!(yes_no(&r[11]), c.has_safe_overflow_for_responses(), "{name}: safe overflow (responses)");
        assert_eq!(yes_no(&r[12]), c.does_support_fire_and_forget_requests(), "{name}: fire and forget");
    }

    let mut all: Vec<String> = ALL_SERVICES.iter().map(|s| s.to_string()).collect();
    all.sort();
    seen.sort();
    assert_eq!(seen, all, "the QoS tables list every service once");

    let timeout = domain.0.config().global.creation_timeout;
    assert_eq!(timeout.as_nanos(), timing::SERVICE_CREATION_TIMEOUT_NS as u128);
}

