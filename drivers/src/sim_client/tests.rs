//! The clients alone, with no orl-sim running: defaults and how silence is reported. The
//! round trips against the real server are sim_server's tests.

use std::time::{Duration, Instant};

use super::protocol::next_request_id;
use super::*;
use crate::camera::CameraError;
use crate::gripper::GripperError;

fn quiet() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

fn lonely_config(test: &str) -> SimClientConfig {
    let mut config = SimClientConfig::new(
        &format!("orl_sim_client_{test}_{}", std::process::id()),
        true,
    );
    config.connect_timeout = Duration::from_millis(30);
    config
}

#[test]
fn default_waits_are_the_topic_deadlines() {
    let config = SimClientConfig::new("ns", true);
    assert_eq!(
        Some(config.state_timeout),
        protocol::SIM_ROBOT_STATE.deadline
    );
    assert_eq!(Some(config.status_timeout), protocol::SIM_STATUS.deadline);
    assert_eq!(
        Some(config.frame_timeout),
        protocol::SIM_DEPTH_FRAME.deadline
    );
    assert!(config.lockstep);
    assert_eq!(SimClientConfig::default().namespace, "");
}

#[test]
fn request_ids_are_unique_and_carry_the_process() {
    let a = next_request_id();
    let b = next_request_id();
    assert_ne!(a, b);
    assert_eq!(a >> 32, u64::from(std::process::id()));
}

#[test]
fn a_displacement_carries_its_object_and_refuses_a_name_too_long() {
    let id = next_request_id();
    let r = protocol::SimRequest::displace(id, "cup", [0.05, 0.0, 0.0])
        .unwrap()
        .with_yaw(0.1);
    assert_eq!(r.id, id);
    assert_eq!(r.kind, protocol::SimRequestKind::Displace);
    assert_eq!(r.displace.object, "cup");
    assert_eq!((r.displace.offset, r.displace.yaw), ([0.05, 0.0, 0.0], 0.1));
    let longest = "x".repeat(protocol::OBJECT_NAME_CAPACITY);
    assert!(protocol::SimRequest::displace(id, &longest, [0.0; 3]).is_ok());
    let err = protocol::SimRequest::displace(id, &format!("{longest}y"), [0.0; 3]).unwrap_err();
    assert!(
        err.to_string()
            .contains(&format!("at most {}", protocol::OBJECT_NAME_CAPACITY)),
        "{err}"
    );
}

#[test]
fn an_absent_server_is_named_within_the_connect_timeout() {
    quiet();
    let config = lonely_config("arm");
    let start = Instant::now();
    let err = SimArm::connect(&config).unwrap_err().to_string();
    let waited = start.elapsed();
    assert!(waited >= config.connect_timeout, "{waited:?}");
    assert!(waited < Duration::from_secs(2), "{waited:?}");
    assert!(err.contains("orl-sim silent"), "{err}");
    assert!(
        err.contains(&format!("{}/orl/sim/robot_state", config.namespace)),
        "{err}"
    );

    let config = lonely_config("gripper");
    match SimGripper::connect(&config) {
        Err(GripperError::Backend(e)) => assert!(e.contains("orl/sim/status"), "{e}"),
        other => panic!("{other:?}"),
    }
    let config = lonely_config("camera");
    assert_eq!(
        SimCamera::connect(&config).unwrap_err(),
        CameraError::Timeout { timeout_ms: 30 }
    );
}
