//! clearance-ros2: the pipeline's decision into ROS 2, with standard message types only
//! (docs/ros2.md). An observer: it reads Alert, Clearance and ArmGeometry without a listener and
//! publishes nothing into the pipeline, so its death or slowness changes no decision.
//!
//! What it publishes is computed here, without DDS, so that it is tested on its own:
//! [`velocity_scale`], [`status`] (the one DiagnosticStatus named `clearance`) and [`markers`].

use clearance_alert::priority::AlarmPriority;
use clearance_alert::{bad_arms_words, pair_words};
use clearance_geometry::LinkRadii;
use clearance_messages::alert::{self, estimates, reason};
use clearance_messages::{Alert, AlertState, ArmGeometry, Clearance};
use clearance_ros2::msg::{
    level, marker, ColorRgba, DiagnosticStatus, Header, KeyValue, Marker, MarkerArray, Point, Pose,
    Quaternion, RosDuration, Vector3,
};

/// The DiagnosticStatus name.
pub const STATUS_NAME: &str = "clearance";
pub const HARDWARE_ID: &str = "clearance";

/// The factor a teleoperation or servo node multiplies its command by (docs/ros2.md):
///
/// - 0 on FAULT, or without a valid analytical axis and surface distance (blind);
/// - otherwise, with `d` the axis distance, `s` the surface distance and `w` the warning
///   threshold (`[alert] warn_axis_m`): the capsules touch when the axis distance is
///   `c = d - s` (the two closest links' radii), and the scale is the smoothstep
///   `x² (3 - 2x)` of `x = clamp((d - c) / (w - c), 0, 1) = clamp(s / (w - c), 0, 1)`:
///   1 at and above the warning threshold, 0 at contact, C¹-continuous, monotone in `d`.
pub fn velocity_scale(alert: &Alert, warn_axis_m: f64) -> f64 {
    if alert.state() == AlertState::Fault {
        return 0.0;
    }
    let both = estimates::AXIS | estimates::SURFACE;
    if alert.estimates & both != both {
        return 0.0;
    }
    let (d, s) = (alert.axis_m, alert.surface_m);
    if !(d.is_finite() && s.is_finite()) {
        return 0.0;
    }
    let contact = d - s;
    let span = warn_axis_m - contact;
    if d >= warn_axis_m {
        return 1.0;
    }
    if span <= 0.0 {
        // The threshold is inside the capsules' contact distance: nothing left to scale.
        return if s > 0.0 { 1.0 } else { 0.0 };
    }
    let x = (s / span).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The `std_msgs/msg/Float64` topics published per decision, in the order of [`floats`].
pub const FLOAT_TOPICS: [&str; 3] = [
    "/clearance/axis_distance",
    "/clearance/surface_distance",
    "/clearance/velocity_scale",
];

/// A decision's values on [`FLOAT_TOPICS`]: the axis and surface distances (NaN where the
/// decision has no valid one: docs/ros2.md) and the [`velocity_scale`].
pub fn floats(alert: &Alert, warn_axis_m: f64) -> [f64; 3] {
    let valid = |v: f64, bit: u32| {
        if alert.estimates & bit != 0 {
            v
        } else {
            f64::NAN
        }
    };
    [
        valid(alert.axis_m, estimates::AXIS),
        valid(alert.surface_m, estimates::SURFACE),
        velocity_scale(alert, warn_axis_m),
    ]
}

/// The alert's reasons in words, e.g. "arms too close; held by hysteresis or hold time".
pub fn reason_words(bits: u32) -> String {
    let words: Vec<&str> = reason::names(bits)
        .into_iter()
        .map(reason::words)
        .filter(|w| !w.is_empty())
        .collect();
    if words.is_empty() {
        "clear".into()
    } else {
        words.join("; ")
    }
}

fn metres(v: f64, valid: bool) -> String {
    if valid && v.is_finite() {
        format!("{v:.4}")
    } else {
        "none".into()
    }
}

/// The one DiagnosticStatus: OK for SAFE, WARN for WARNING, ERROR for FAULT, STALE when no
/// Alert has come for the stale limit (`alert` None, or `stale`); its values the distances, the
/// closest links (from the Clearance of the same seq, when the observer has it), the pair the
/// decision is about, the invalid arms and the seq; with three or more arms every pair's
/// distances too (`pair_2_3_axis_distance_m`, ...). The message names the invalid arms of a
/// FAULT ("arm 3 invalid") and, with three or more arms, the pair.
pub fn status(
    alert: Option<&Alert>,
    clearance: Option<&Clearance>,
    stale: bool,
) -> DiagnosticStatus {
    let mut st = DiagnosticStatus {
        name: STATUS_NAME.into(),
        hardware_id: HARDWARE_ID.into(),
        ..Default::default()
    };
    let Some(a) = alert.filter(|_| !stale) else {
        st.level = level::STALE;
        st.message = match alert {
            None => "no decision from the pipeline yet".into(),
            Some(a) => format!("no decision from the pipeline since seq {}", a.seq),
        };
        // No Alert to take a priority from: unknown, never "none" (the level says STALE).
        st.values = vec![kv("state", "STALE"), kv("priority", "unknown")];
        return st;
    };
    let state = a.state();
    st.level = match state {
        AlertState::Safe => level::OK,
        AlertState::Warning => level::WARN,
        AlertState::Fault => level::ERROR,
    };
    // The alarm priority as the Alert carries it (an unknown code is high: fail-safe), as a value
    // and in words and marks, so that a lab's tools need not map the state themselves.
    let priority = AlarmPriority::from_code(a.priority()).unwrap_or(AlarmPriority::High);
    let links = clearance.filter(|c| c.seq == a.seq);
    let pair = pair_words(a.arms, a.links);
    let many = links.is_some_and(|c| c.pair_count > 1);
    let mut message = format!(
        "{}, {}{}: {}",
        state.name(),
        priority.words(),
        if priority.marks().is_empty() {
            String::new()
        } else {
            format!(" {}", priority.marks())
        },
        reason_words(a.reason)
    );
    if many && !pair.is_empty() && state != AlertState::Fault {
        message.push_str(&format!(" ({pair})"));
    }
    if a.bad_arms != 0 {
        message.push_str(&format!("; {}", bad_arms_words(a.bad_arms)));
    }
    st.message = message;
    let e = a.estimates;
    let mesh = clearance
        .filter(|c| c.seq == a.seq && c.flags & clearance_messages::clearance::MESH_VALID != 0);
    // A distance of the decision: metres where its estimate is in the decision, else "none".
    let estimate = |key: &str, v: f64, bit: u32| kv(key, &metres(v, e & bit != 0));
    st.values = vec![
        kv("state", state.name()),
        kv("priority", alert::priority::name(priority.code())),
        kv("seq", &a.seq.to_string()),
        estimate("axis_distance_m", a.axis_m, estimates::AXIS),
        estimate("surface_distance_m", a.surface_m, estimates::SURFACE),
        kv(
            "mesh_distance_m",
            &metres(mesh.map_or(f64::NAN, |c| c.mesh.distance_m), mesh.is_some()),
        ),
        estimate("neural_distance_m", a.neural_m, estimates::NEURAL),
        estimate(
            "predicted_distance_m",
            a.predicted_axis_m,
            estimates::PREDICTION,
        ),
        kv(
            "closest_links",
            &links.map_or("none".into(), |c| {
                // The pair's arms (1 and 2 where the sample names none).
                let [r1, r2] = match c.axis.arms {
                    [0, _] => [1, 2],
                    arms => arms,
                };
                format!(
                    "robot {r1} link {}, robot {r2} link {}",
                    c.axis.link[0], c.axis.link[1]
                )
            }),
        ),
        kv("pair", if pair.is_empty() { "none" } else { &pair }),
        kv(
            "arms_invalid",
            &match a.bad_arms {
                0 => "none".to_owned(),
                bits => bad_arms_words(bits),
            },
        ),
        kv("reasons", &reason::names(a.reason).join("|")),
    ];
    // Every pair's own distances with three or more arms (two arms: the top values are the pair's).
    if let Some(c) = links.filter(|c| c.pair_count > 1) {
        for p in c.pairs() {
            let [i, j] = p.axis.arms;
            if i == 0 {
                continue;
            }
            let valid = c.is_valid();
            st.values.push(kv(
                &format!("pair_{i}_{j}_axis_distance_m"),
                &metres(p.axis.distance_m, valid),
            ));
            st.values.push(kv(
                &format!("pair_{i}_{j}_surface_distance_m"),
                &metres(p.surface.distance_m, valid),
            ));
        }
    }
    st
}

fn kv(key: &str, value: &str) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.into(),
    }
}

fn point(p: &[f64; 3]) -> Point {
    Point {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

const RED: ColorRgba = ColorRgba {
    r: 1.0,
    g: 0.1,
    b: 0.1,
    a: 1.0,
};

/// Each arm's colour: arm 1 blue, arm 2 orange, arm 3 teal, arm 4 violet (the view's).
fn arm_color(arm: usize) -> ColorRgba {
    let (r, g, b) = match arm {
        0 => (0.2, 0.5, 1.0),
        1 => (1.0, 0.6, 0.1),
        2 => (0.1, 0.7, 0.6),
        _ => (0.6, 0.3, 0.9),
    };
    ColorRgba { r, g, b, a: 0.5 }
}

const PAIR_YELLOW: ColorRgba = ColorRgba {
    r: 1.0,
    g: 0.85,
    b: 0.1,
    a: 1.0,
};

/// The rotation that turns +z onto the unit vector `u`.
fn z_onto(u: [f64; 3]) -> Quaternion {
    let (x, y, z) = (u[0], u[1], u[2]);
    // Half-way quaternion between (0, 0, 1) and u: (cross, 1 + dot), normalised.
    let (qx, qy, qz, qw) = (-y, x, 0.0, 1.0 + z);
    let n = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
    if n < 1e-9 {
        // u = -z: half a turn about x.
        return Quaternion {
            x: 1.0,
            y: 0.0,
            z: 0.0,
            w: 0.0,
        };
    }
    Quaternion {
        x: qx / n,
        y: qy / n,
        z: qz / n,
        w: qw / n,
    }
}

/// rviz markers in `frame` (robot 1's base): each link's capsule (a cylinder between its two
/// model points and a sphere list at its ends) per arm (namespaces `robot_1` .. `robot_4`), and
/// the closest pair of the surface distance as a red line between its witness points; with three
/// or more arms every pair's witness line too (namespace `pairs`, yellow) and its label (arms and
/// surface distance, namespace `pair_labels`). The first marker deletes the previous set
/// (DELETEALL), so that a link without geometry never lingers.
pub fn markers(
    geometry: &ArmGeometry,
    radii: &LinkRadii,
    clearance: Option<&Clearance>,
    frame: &str,
    stamp: clearance_ros2::msg::Time,
) -> MarkerArray {
    let header = Header {
        stamp,
        frame_id: frame.into(),
    };
    let base = |ns: &str, id: i32, kind: i32| Marker {
        header: header.clone(),
        ns: ns.into(),
        id,
        r#type: kind,
        action: marker::ADD,
        pose: Pose::default(),
        lifetime: RosDuration { sec: 1, nanosec: 0 },
        ..Default::default()
    };
    let mut out = vec![Marker {
        header: header.clone(),
        action: marker::DELETEALL,
        ..Default::default()
    }];
    if geometry.flags & clearance_messages::geometry::VALID != 0 {
        for arm in 0..geometry.arms() {
            let n = geometry.point_count[arm] as usize;
            let pts = &geometry.points[arm];
            for link in 0..n.saturating_sub(1) {
                let (a, b) = (pts[link], pts[link + 1]);
                let r = radii.0.get(link).copied().unwrap_or(0.05);
                let v = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                let id = (arm * 16 + link) as i32;
                let ns = format!("robot_{}", arm + 1);
                let ns = ns.as_str();
                if len > 1e-9 {
                    let mut c = base(ns, id, marker::CYLINDER);
                    c.pose = Pose {
                        position: point(&[
                            (a[0] + b[0]) / 2.0,
                            (a[1] + b[1]) / 2.0,
                            (a[2] + b[2]) / 2.0,
                        ]),
                        orientation: z_onto([v[0] / len, v[1] / len, v[2] / len]),
                    };
                    c.scale = Vector3 {
                        x: 2.0 * r,
                        y: 2.0 * r,
                        z: len,
                    };
                    c.color = arm_color(arm);
                    out.push(c);
                }
                let mut s = base(ns, id + 8, marker::SPHERE_LIST);
                s.scale = Vector3 {
                    x: 2.0 * r,
                    y: 2.0 * r,
                    z: 2.0 * r,
                };
                s.points = vec![point(&a), point(&b)];
                s.color = arm_color(arm);
                out.push(s);
            }
        }
    }
    // Every pair's witness line and label, with three or more arms (two: the closest pair's).
    for (k, p) in clearance
        .filter(|c| c.pair_count > 1)
        .map_or(&[][..], |c| c.pairs())
        .iter()
        .enumerate()
        .filter(|(_, p)| p.surface.distance_m.is_finite() && p.surface.arms[0] != 0)
    {
        let (a, b) = (p.surface.witness[0], p.surface.witness[1]);
        let mut l = base("pairs", k as i32, marker::LINE_STRIP);
        l.scale = Vector3 {
            x: 0.003,
            ..Default::default()
        };
        l.color = PAIR_YELLOW;
        l.points = vec![point(&a), point(&b)];
        out.push(l);
        let mut t = base("pair_labels", k as i32, marker::TEXT_VIEW_FACING);
        t.pose.position = point(&[
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            (a[2] + b[2]) / 2.0 + 0.03,
        ]);
        t.scale = Vector3 {
            z: 0.04,
            ..Default::default()
        };
        t.color = PAIR_YELLOW;
        t.text = format!(
            "arms {}-{}: {:.3} m",
            p.surface.arms[0], p.surface.arms[1], p.surface.distance_m
        );
        out.push(t);
    }
    if let Some(c) = clearance.filter(|c| c.surface.distance_m.is_finite()) {
        let mut l = base("closest_pair", 0, marker::LINE_STRIP);
        l.scale = Vector3 {
            x: 0.005,
            ..Default::default()
        };
        l.color = RED;
        l.points = vec![point(&c.surface.witness[0]), point(&c.surface.witness[1])];
        out.push(l);
    }
    MarkerArray { markers: out }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clearance_messages::alert::priority;
    use clearance_messages::Stamps;

    fn alert(state: AlertState, axis: f64, surface: f64) -> Alert {
        Alert {
            seq: 7,
            t_acquired_ns: 1,
            stamps: Stamps::default(),
            axis_m: axis,
            surface_m: surface,
            neural_m: f64::NAN,
            state: state as u8,
            priority: 0,
            _pad: [0; 2],
            reason: 0,
            estimates: estimates::AXIS | estimates::SURFACE,
            _pad2: 0,
            axis_rate_m_s: 0.0,
            predicted_axis_m: f64::NAN,
            time_to_threshold_s: f64::NAN,
            arms: [1, 2],
            links: [7, 7],
            bad_arms: 0,
            _pad3: [0; 3],
        }
    }

    #[test]
    fn velocity_scale_is_one_above_the_threshold_zero_at_contact_and_smooth_between() {
        let w = 0.2;
        // Radii sum 0.126 m: contact at axis 0.126.
        let at = |d: f64| velocity_scale(&alert(AlertState::Warning, d, d - 0.126), w);
        assert_eq!(at(0.5), 1.0);
        assert_eq!(at(0.2), 1.0);
        assert_eq!(at(0.126), 0.0);
        assert_eq!(at(0.1), 0.0);
        let mid = at(0.163);
        assert!((mid - 0.5).abs() < 1e-9, "{mid}");
        let mut last = 0.0;
        for k in 0..=100 {
            let v = at(0.126 + 0.074 * k as f64 / 100.0);
            assert!((0.0..=1.0).contains(&v) && v >= last - 1e-12);
            last = v;
        }
        // Near both ends the slope vanishes (no jump in the command).
        assert!(at(0.1265) < 1e-3 && at(0.1995) > 1.0 - 1e-3);
        assert_eq!(velocity_scale(&alert(AlertState::Fault, 0.5, 0.4), w), 0.0);
        let mut blind = alert(AlertState::Safe, 0.5, 0.4);
        blind.estimates = 0;
        assert_eq!(velocity_scale(&blind, w), 0.0);
    }

    #[test]
    fn floats_are_nan_without_their_estimate() {
        let a = alert(AlertState::Safe, 0.5, 0.4);
        assert_eq!(floats(&a, 0.2), [0.5, 0.4, 1.0]);
        let mut blind = a;
        blind.estimates = 0;
        let f = floats(&blind, 0.2);
        assert!(f[0].is_nan() && f[1].is_nan() && f[2] == 0.0, "{f:?}");
    }

    #[test]
    fn status_levels_follow_the_state() {
        let s = status(Some(&alert(AlertState::Safe, 0.5, 0.4)), None, false);
        assert_eq!((s.level, s.name.as_str()), (level::OK, "clearance"));
        assert!(s
            .values
            .iter()
            .any(|kv| kv.key == "axis_distance_m" && kv.value == "0.5000"));
        assert_eq!(
            status(Some(&alert(AlertState::Warning, 0.1, 0.0)), None, false).level,
            level::WARN
        );
        let mut f = alert(AlertState::Fault, 0.5, 0.4);
        f.reason = reason::STALE_INPUT;
        f.priority = priority::HIGH;
        let s = status(Some(&f), None, false);
        assert_eq!(s.level, level::ERROR);
        assert!(
            s.message.starts_with("FAULT, high priority !!!: ") && s.message.contains("blind"),
            "{}",
            s.message
        );
        assert_eq!(value(&s, "priority"), "high");
        assert_eq!(status(Some(&f), None, true).level, level::STALE);
        assert_eq!(status(None, None, false).level, level::STALE);
        assert_eq!(value(&status(None, None, false), "priority"), "unknown");
    }

    fn value<'a>(s: &'a DiagnosticStatus, key: &str) -> &'a str {
        &s.values.iter().find(|kv| kv.key == key).unwrap().value
    }

    #[test]
    fn status_carries_the_alerts_priority_as_a_value_and_in_words() {
        let mut w = alert(AlertState::Warning, 0.1, 0.05);
        w.priority = priority::MEDIUM;
        w.reason = reason::AXIS_BELOW_THRESHOLD;
        let s = status(Some(&w), None, false);
        assert_eq!(value(&s, "priority"), "medium");
        assert!(
            s.message.starts_with("WARNING, medium priority !!: "),
            "{}",
            s.message
        );
        let safe = status(Some(&alert(AlertState::Safe, 0.5, 0.4)), None, false);
        assert_eq!(value(&safe, "priority"), "none");
        assert!(
            safe.message.starts_with("SAFE, no alarm: "),
            "{}",
            safe.message
        );
        // Contact while WARNING is high priority: the Alert's code, not the state's.
        let mut touch = alert(AlertState::Warning, 0.1, 0.0);
        touch.priority = priority::HIGH;
        assert_eq!(
            value(&status(Some(&touch), None, false), "priority"),
            "high"
        );
        // An unknown code is high (fail-safe).
        touch.priority = 9;
        assert_eq!(
            value(&status(Some(&touch), None, false), "priority"),
            "high"
        );
    }

    /// Three arms, each a straight column of points 0.1 m apart at x = 0, 1, 2; every pair's
    /// clearance with its witness points, pair 2-3 the closest.
    fn three_arms() -> (ArmGeometry, Clearance) {
        use clearance_messages::clearance::{ClosestPair, PairClearance};
        let mut g = ArmGeometry::invalid(5, 1, Stamps::default(), 0);
        g.arm_count = 3;
        g.flags = clearance_messages::geometry::VALID;
        for arm in 0..3 {
            g.point_count[arm] = 8;
            for p in 0..8 {
                g.points[arm][p] = [arm as f64, 0.0, 0.1 * p as f64];
            }
        }
        let mut c = Clearance::invalid(5, 1, Stamps::default(), 0);
        c.flags = clearance_messages::geometry::VALID;
        c.pair_count = 3;
        for (k, (i, j)) in clearance_messages::PAIRS[..3].iter().enumerate() {
            let d = if (*i, *j) == (1, 2) { 0.15 } else { 0.9 };
            let pair = ClosestPair {
                distance_m: d,
                witness: [[*i as f64, 0.0, 0.5], [*j as f64, 0.0, 0.5]],
                link: [7, 7],
                arms: [*i as u8 + 1, *j as u8 + 1],
                _pad: [0; 4],
            };
            c.pairs[k] = PairClearance {
                axis: pair,
                surface: ClosestPair {
                    distance_m: d - 0.1,
                    ..pair
                },
                ..PairClearance::NONE
            };
        }
        c.axis = c.pairs[2].axis;
        c.surface = c.pairs[2].surface;
        (g, c)
    }

    #[test]
    fn markers_carry_every_arm_and_every_pairs_witness_line() {
        let (g, c) = three_arms();
        let radii = LinkRadii([0.05; 8]);
        let m = markers(&g, &radii, Some(&c), "arm_1_base_link", Default::default()).markers;
        for arm in 1..=3 {
            let ns = format!("robot_{arm}");
            let cylinders = m
                .iter()
                .filter(|m| m.ns == ns && m.r#type == marker::CYLINDER)
                .count();
            assert_eq!(cylinders, 7, "{ns}");
        }
        let lines: Vec<&Marker> = m.iter().filter(|m| m.ns == "pairs").collect();
        assert_eq!(lines.len(), 3, "{m:?}");
        assert!(lines.iter().all(|l| l.points.len() == 2));
        let labels: Vec<&str> = m
            .iter()
            .filter(|m| m.ns == "pair_labels")
            .map(|m| m.text.as_str())
            .collect();
        assert_eq!(
            labels,
            [
                "arms 1-2: 0.800 m",
                "arms 1-3: 0.800 m",
                "arms 2-3: 0.050 m"
            ]
        );
        let closest = m.iter().find(|m| m.ns == "closest_pair").unwrap();
        assert_eq!(closest.points[0].x, 1.0);
        assert_eq!(closest.points[1].x, 2.0);
        // Two arms: the one pair is the closest pair's line, no pair lines beside it.
        let mut two = g;
        two.arm_count = 2;
        let mut c2 = c;
        c2.pair_count = 1;
        let m = markers(&two, &radii, Some(&c2), "f", Default::default()).markers;
        assert!(m.iter().all(|m| m.ns != "pairs" && m.ns != "robot_3"));
        assert!(m.iter().any(|m| m.ns == "robot_2"));
    }

    #[test]
    fn status_names_the_pair_every_pairs_distances_and_an_invalid_arm() {
        let (_, c) = three_arms();
        let mut w = alert(AlertState::Warning, 0.15, 0.05);
        w.seq = c.seq;
        w.arms = [2, 3];
        w.priority = priority::MEDIUM;
        w.reason = reason::AXIS_BELOW_THRESHOLD;
        let s = status(Some(&w), Some(&c), false);
        assert_eq!(value(&s, "pair"), "arm 2 and arm 3, links 7 and 7");
        assert_eq!(value(&s, "closest_links"), "robot 2 link 7, robot 3 link 7");
        assert_eq!(value(&s, "pair_2_3_axis_distance_m"), "0.1500");
        assert_eq!(value(&s, "pair_1_3_surface_distance_m"), "0.8000");
        assert_eq!(value(&s, "arms_invalid"), "none");
        assert!(
            s.message.ends_with("(arm 2 and arm 3, links 7 and 7)"),
            "{}",
            s.message
        );
        let mut f = alert(AlertState::Fault, f64::NAN, f64::NAN);
        f.bad_arms = 0b100;
        f.arms = [0, 0];
        f.reason = reason::STALE_INPUT;
        let s = status(Some(&f), None, false);
        assert_eq!(value(&s, "arms_invalid"), "arm 3 invalid");
        assert!(s.message.ends_with("; arm 3 invalid"), "{}", s.message);
        assert_eq!(value(&s, "pair"), "none");
        // Two arms: no per-pair values, no pair in the message.
        let two = status(Some(&alert(AlertState::Safe, 0.5, 0.4)), None, false);
        assert!(two.values.iter().all(|kv| !kv.key.starts_with("pair_")));
        assert_eq!(two.message, "SAFE, no alarm: clear");
    }

    #[test]
    fn z_onto_turns_z_onto_the_axis() {
        for u in [
            [1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0],
            [0.0, 0.6, 0.8],
            [0.0, 0.0, 1.0],
        ] {
            let q = z_onto(u);
            let r = nalgebra_free_rotate(q, [0.0, 0.0, 1.0]);
            for k in 0..3 {
                assert!((r[k] - u[k]).abs() < 1e-9, "{u:?} -> {r:?}");
            }
        }
    }

    /// v rotated by the unit quaternion q.
    fn nalgebra_free_rotate(q: Quaternion, v: [f64; 3]) -> [f64; 3] {
        let (x, y, z, w) = (q.x, q.y, q.z, q.w);
        let t = [
            2.0 * (y * v[2] - z * v[1]),
            2.0 * (z * v[0] - x * v[2]),
            2.0 * (x * v[1] - y * v[0]),
        ];
        [
            v[0] + w * t[0] + (y * t[2] - z * t[1]),
            v[1] + w * t[1] + (z * t[0] - x * t[2]),
            v[2] + w * t[2] + (x * t[1] - y * t[0]),
        ]
    }
}
