//! The trajectory a clearance-sim-gen3 process plays (the library half of the binary, so that
//! its tests check exactly what the binary sends).
//!
//! A scenario's arm is played sample by sample at the scenario's rate, as a Gen3 reports its
//! 1 kHz feedback: the joint angles of sample `i` together with their exact time derivatives
//! from the same sample (the mock scenarios publish the derivatives of their trajectories:
//! shared/scenario), so that the velocities on the wire are the derivatives of
//! the positions on the wire; after the end the arm stands still (velocity 0). A scenario's
//! `noise_rad` is position measurement noise: it is on the angles, not on the velocities.

use clearance_hardware::kortex::sim::Sampled;
use clearance_scenario::{Scenario, ScenarioError};
use std::path::Path;

/// Arm `arm` (1 to the scenario's arm count) of the scenario in `path`, as the simulator plays
/// it; an arm the scenario does not have is an error naming both.
pub fn scenario_arm(path: &Path, arm: u8) -> Result<Sampled, ScenarioError> {
    let scenario = Scenario::load(path)?;
    if usize::from(arm) > scenario.arms {
        return Err(ScenarioError::Invalid {
            path: path.to_owned(),
            message: format!("--arm {arm}: the scenario has {} arms", scenario.arms),
        });
    }
    Ok(arm_of(&scenario, arm))
}

/// Arm `arm` (1 to 4) of `scenario`.
pub fn arm_of(scenario: &Scenario, arm: u8) -> Sampled {
    let off = (usize::from(arm.clamp(1, 4)) - 1) * 7;
    let samples = scenario
        .run(1)
        .map(|s| {
            let q: [f64; 7] = std::array::from_fn(|j| s.q[off + j]);
            let dq: [f64; 7] = std::array::from_fn(|j| s.dq[off + j]);
            (q, dq)
        })
        .collect();
    Sampled {
        rate_hz: scenario.rate_hz,
        samples,
    }
}
