//! Bits into words an operator reads from two metres.

use clearance_messages::alert::reason;
use clearance_messages::health::fault;
use clearance_messages::{StageHealth, StageStatus};

use crate::model::StageRow;

/// The reasons of an Alert (`Alert::reason` bits) in words, most important first.
pub fn alert_reasons(bits: u32, warn_m: f64) -> Vec<String> {
    let table: [(u32, String); 11] = [
        (reason::STAGE_DOWN, "a pipeline stage is down".into()),
        (reason::STALE_INPUT, "no fresh data from the arms".into()),
        (reason::INVALID_DATA, "invalid data from the arms".into()),
        (reason::SAMPLES_LOST, "samples were lost".into()),
        (reason::BUDGET_MISSED, "a latency budget was missed".into()),
        (
            reason::DISAGREEMENT,
            "the two distance estimates disagree".into(),
        ),
        (
            reason::AXIS_BELOW_THRESHOLD,
            format!("arms closer than {warn_m:.2} m"),
        ),
        (
            reason::NEURAL_BELOW_THRESHOLD,
            format!("neural estimate below {warn_m:.2} m"),
        ),
        (
            reason::SURFACE_BELOW_THRESHOLD,
            "capsule surfaces too close".into(),
        ),
        (
            reason::MESH_BELOW_THRESHOLD,
            "arm shapes (meshes) too close".into(),
        ),
        (reason::HELD, "held until the distance stays clear".into()),
    ];
    table
        .into_iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, w)| w)
        .collect()
}

/// The fault bits of a stage in words.
pub fn stage_faults(bits: u32) -> Vec<&'static str> {
    const TABLE: [(u32, &str); 11] = [
        (fault::CRASHED, "crashed"),
        (fault::RESTARTING, "restarting"),
        (fault::DEAD, "dead"),
        (fault::START_FAILED, "could not start"),
        (fault::OUTPUT_SILENT, "output silent"),
        (fault::INPUT_CLOSED, "input closed"),
        (fault::HOP_BUDGET, "hop over budget"),
        (fault::END_TO_END_BUDGET, "end to end over budget"),
        (
            fault::SOURCE_REFUSED,
            "source refuses it (check credentials, host, firmware)",
        ),
        (fault::NOT_RECORDING, "cannot write (disk full or failing)"),
        (fault::DROPPING, "samples not recorded"),
    ];
    TABLE
        .iter()
        .filter(|(b, _)| bits & b != 0)
        .map(|(_, w)| *w)
        .collect()
}

pub fn stage_row(s: &StageHealth) -> StageRow {
    StageRow {
        name: s.name().to_owned(),
        status: match s.status() {
            Some(StageStatus::Starting) => "starting",
            Some(StageStatus::Alive) => "alive",
            Some(StageStatus::Restarting) => "restarting",
            Some(StageStatus::Dead) => "dead",
            None => "unknown",
        },
        healthy: s.is_healthy(),
        pid: s.pid,
        restarts: s.restarts,
        faults: stage_faults(s.faults),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reasons_in_words() {
        assert!(alert_reasons(0, 0.2).is_empty());
        let w = alert_reasons(reason::AXIS_BELOW_THRESHOLD | reason::STALE_INPUT, 0.2);
        assert_eq!(
            w,
            vec!["no fresh data from the arms", "arms closer than 0.20 m"]
        );
        assert_eq!(
            stage_faults(fault::CRASHED | fault::OUTPUT_SILENT),
            vec!["crashed", "output silent"]
        );
    }
}
