//! Kortex costs: decoding one Feedback datagram, and one RefreshFeedback round trip (request,
//! simulated arm, response, decode) on loopback with the real client and server code.
//!   cargo bench -p clearance-hardware --bench kortex

use clearance_hardware::kortex::sim::{SimConfig, SimGen3, Still};
use clearance_hardware::kortex::wire::{self, ActuatorFeedback, Feedback, HeaderFields};
use clearance_hardware::kortex::{ArmClient, ArmConfig};
use clearance_hardware::ndi::capi::{decode_bx, encode_bx, BxReply, BxTool};
use clearance_hardware::ndi::MarkerPose;
use criterion::{criterion_group, criterion_main, Criterion};
use prost::Message;
use std::hint::black_box;
use std::sync::Arc;

fn decode(c: &mut Criterion) {
    let fb = Feedback {
        frame_id: 7,
        base: Some(Default::default()),
        actuators: (0..7)
            .map(|j| ActuatorFeedback {
                position: 10.0 * j as f32,
                velocity: 1.0,
                ..Default::default()
            })
            .collect(),
    }
    .encode_to_vec();
    let h = HeaderFields::request(1, 2, wire::uid::REFRESH_FEEDBACK, fb.len());
    let datagram = wire::encode_frame(&h, &fb);
    c.bench_function("kortex decode feedback datagram", |b| {
        b.iter(|| {
            let f = wire::decode_frame(black_box(&datagram)).unwrap();
            wire::decode_feedback(&f.payload).unwrap()
        })
    });
    let pose = MarkerPose {
        q: [1.0, 0.0, 0.0, 0.0],
        t_mm: [1.0, 2.0, 3.0],
        error_mm: 0.1,
    };
    let bx = encode_bx(&BxReply {
        tools: (1..=2)
            .map(|h| BxTool {
                handle: h,
                pose: Ok(pose),
                port_status: 0x31,
                frame: 9,
            })
            .collect(),
        system_status: 0,
    });
    c.bench_function("ndi decode BX two tools", |b| {
        b.iter(|| decode_bx(black_box(&bx)).unwrap())
    });
}

fn round_trip(c: &mut Criterion) {
    let sim = SimGen3::start(SimConfig::loopback(), Arc::new(Still([0.1; 7]))).unwrap();
    let mut cfg = ArmConfig::new("127.0.0.1", sim.tcp_addr().port(), sim.udp_addr().port());
    cfg.request_timeout_us = 100_000;
    let mut client = ArmClient::new(cfg);
    client.poll().unwrap();
    c.bench_function("kortex RefreshFeedback round trip (loopback sim)", |b| {
        b.iter(|| client.poll().unwrap())
    });
}

criterion_group!(benches, decode, round_trip);
criterion_main!(benches);
