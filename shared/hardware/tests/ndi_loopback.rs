//! The Combined API client against the simulated NDI sensor on a real loopback socket, and the
//! base transform computed from what it tracks.

use clearance_hardware::base_pose::{BaseInvalid, BasePoseHold, Calibration};
use clearance_hardware::ndi::capi::{CapiClient, CapiError};
use clearance_hardware::ndi::sim::{SimBehaviour, SimNdi, SimTool};
use clearance_hardware::ndi::{MarkerPose, PoseProblem};
use std::time::Duration;

fn marker(t_mm: [f64; 3]) -> SimTool {
    SimTool {
        pose: MarkerPose {
            q: [1.0, 0.0, 0.0, 0.0],
            t_mm,
            error_mm: 0.2,
        },
        missing: false,
        out_of_volume: false,
    }
}

fn start(corrupt_every: u64) -> SimNdi {
    SimNdi::start(
        [127, 0, 0, 1].into(),
        0,
        SimBehaviour {
            tools: vec![marker([0.0, 0.0, -1500.0]), marker([800.0, 100.0, -1500.0])],
            rate_hz: 60.0,
            corrupt_every,
            silent: false,
        },
    )
    .unwrap()
}

fn tracking(s: &SimNdi) -> CapiClient {
    let mut c = CapiClient::connect(s.addr(), Duration::from_millis(200)).unwrap();
    c.start_tracking(&[None, None]).unwrap();
    assert_eq!(c.handles, vec![1, 2]);
    c
}

#[test]
fn init_to_tstart_then_bx_gives_the_base_transform() {
    let s = start(0);
    let mut c = tracking(&s);
    let bx = c.bx().unwrap();
    assert_eq!(bx.tools.len(), 2);
    let cal = Calibration {
        translation_m: [0.0; 3],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
    };
    let mut hold = BasePoseHold::new(&cal, &cal, 50.0).unwrap();
    hold.update(1_000, &bx.tools[0].pose, &bx.tools[1].pose);
    let base = hold.at(2_000).unwrap();
    assert!((base.position[0] - 0.8).abs() < 1e-6 && (base.position[1] - 0.1).abs() < 1e-6);
    // Frame numbers advance at the tracker's rate.
    std::thread::sleep(Duration::from_millis(40));
    assert!(c.bx().unwrap().tools[0].frame > bx.tools[0].frame);
    c.stop_tracking().unwrap();
}

#[test]
fn crc_errors_are_detected_and_counted() {
    let s = start(3);
    let mut c = tracking(&s);
    let mut crc_errors = 0;
    for _ in 0..9 {
        match c.bx() {
            Ok(_) => {}
            Err(CapiError::Crc { .. }) => crc_errors += 1,
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(crc_errors, 3);
}

#[test]
fn tracker_silence_is_a_timeout_and_makes_the_base_stale() {
    let s = start(0);
    let mut c = tracking(&s);
    let cal = Calibration {
        translation_m: [0.0; 3],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
    };
    let mut hold = BasePoseHold::new(&cal, &cal, 50.0).unwrap();
    let bx = c.bx().unwrap();
    let t0 = clearance_hardware::monotonic_ns();
    hold.update(t0, &bx.tools[0].pose, &bx.tools[1].pose);
    s.update(|b| b.silent = true);
    let e = c.bx().unwrap_err();
    assert!(matches!(e, CapiError::Timeout { .. }), "{e}");
    let t1 = clearance_hardware::monotonic_ns();
    assert!(t1 - t0 >= 150_000_000, "waited the 200 ms timeout");
    assert!(matches!(hold.at(t1), Err(BaseInvalid::Stale { .. })));
}

#[test]
fn missing_and_out_of_volume_markers_invalidate_the_base() {
    let s = start(0);
    let mut c = tracking(&s);
    let cal = Calibration {
        translation_m: [0.0; 3],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
    };
    let mut hold = BasePoseHold::new(&cal, &cal, 50.0).unwrap();
    s.update(|b| b.tools[1].missing = true);
    let bx = c.bx().unwrap();
    assert_eq!(bx.tools[1].pose, Err(PoseProblem::Missing));
    hold.update(10, &bx.tools[0].pose, &bx.tools[1].pose);
    assert_eq!(hold.at(11), Err(BaseInvalid::Missing { robot: 2 }));
    s.update(|b| {
        b.tools[1].missing = false;
        b.tools[0].out_of_volume = true;
    });
    let bx = c.bx().unwrap();
    hold.update(20, &bx.tools[0].pose, &bx.tools[1].pose);
    assert_eq!(hold.at(21), Err(BaseInvalid::OutOfVolume { robot: 1 }));
}

#[test]
fn error_replies_are_surfaced() {
    let s = start(0);
    let mut c = CapiClient::connect(s.addr(), Duration::from_millis(200)).unwrap();
    c.command("INIT:").unwrap();
    // BX before TSTART: the sensor answers ERROR0C.
    match c.bx() {
        Err(CapiError::ErrorReply { code, .. }) => assert_eq!(code, "0C"),
        other => panic!("{other:?}"),
    }
    match c.command("NOPE:") {
        Err(CapiError::ErrorReply { code, .. }) => assert_eq!(code, "01"),
        other => panic!("{other:?}"),
    }
}
