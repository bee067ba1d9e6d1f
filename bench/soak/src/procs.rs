//! Memory and open file descriptors of every process of the pipeline, by stage name, at the
//! start and at the end of the soak (the latency harness's /proc reader plus a count of
//! /proc/<pid>/fd).

use serde::Serialize;

use crate::observe::HealthRecord;

// The latency harness's reader of /proc/<pid>/stat and status, shared rather than copied.
#[allow(dead_code)]
#[path = "../../latency/src/procstat.rs"]
mod procstat;

/// One process at one moment.
#[derive(Debug, Clone, Serialize)]
pub struct Reading {
    pub name: String,
    pub pid: u32,
    pub rss_kb: u64,
    pub fds: u64,
}

/// Every stage process Health lists (with a pid) plus the supervisor.
pub fn read_all(health: Option<&HealthRecord>, supervisor_pid: u32) -> Vec<Reading> {
    let mut out = Vec::new();
    let mut add = |name: &str, pid: u32| {
        if pid == 0 {
            return;
        }
        if let (Some(s), Some(fds)) = (procstat::read(pid), fd_count(pid)) {
            out.push(Reading {
                name: name.to_owned(),
                pid,
                rss_kb: s.rss_kb,
                fds,
            });
        }
    };
    add("supervisor", supervisor_pid);
    if let Some(h) = health {
        for s in &h.stages {
            add(&s.name, s.pid);
        }
    }
    out
}

fn fd_count(pid: u32) -> Option<u64> {
    Some(std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64)
}

pub fn load_average_1min() -> f64 {
    procstat::load_average_1min()
}

/// What `uptime` says now (the time, how long up, the load averages), else /proc/loadavg.
pub fn uptime() -> String {
    std::process::Command::new("uptime")
        .stdin(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
        .or_else(|| {
            std::fs::read_to_string("/proc/loadavg")
                .ok()
                .map(|l| format!("load average (/proc/loadavg): {}", l.trim()))
        })
        .unwrap_or_default()
}

/// The first and the last reading of one stage's longest-lived process.
#[derive(Debug, Clone, Serialize)]
pub struct Flatness {
    pub name: String,
    pub pid: u32,
    /// Seconds between its first and its last reading (a stage killed by the soak is judged on
    /// the process that lived longest, from its first steady reading to its last).
    pub span_s: f64,
    /// Processes the stage had over the soak.
    pub processes: usize,
    pub rss_start_kb: u64,
    pub rss_end_kb: u64,
    pub fds_start: u64,
    pub fds_end: u64,
    pub flat: bool,
}

/// Growth allowed between the readings: 10 % or 4 MiB of resident memory, whichever is more
/// (allocator arenas and first-touched pages settle), and 2 file descriptors (a client socket of
/// the view or a simulator may be open at either moment). A leak per injection exceeds either
/// over a soak of many injections.
pub const RSS_SLACK_KB: u64 = 4096;
pub const RSS_SLACK_SHARE: f64 = 0.10;
pub const FD_SLACK: u64 = 2;

/// `snapshots`: readings taken at steady moments (seconds, readings), in time order.
pub fn compare(snapshots: &[(f64, Vec<Reading>)]) -> Vec<Flatness> {
    let mut names: Vec<&str> = Vec::new();
    for (_, rs) in snapshots {
        for r in rs {
            if !names.contains(&r.name.as_str()) {
                names.push(&r.name);
            }
        }
    }
    names
        .iter()
        .filter_map(|name| {
            let seen = |pid: u32| {
                snapshots
                    .iter()
                    .filter_map(|(t, rs)| {
                        rs.iter()
                            .find(|r| r.name == *name && r.pid == pid)
                            .map(|r| (*t, r))
                    })
                    .collect::<Vec<_>>()
            };
            let mut pids: Vec<u32> = snapshots
                .iter()
                .flat_map(|(_, rs)| rs.iter().filter(|r| r.name == *name).map(|r| r.pid))
                .collect();
            pids.dedup();
            let processes = {
                let mut p = pids.clone();
                p.sort_unstable();
                p.dedup();
                p.len()
            };
            let (first, last) = pids
                .iter()
                .map(|&pid| seen(pid))
                .filter(|v| !v.is_empty())
                .map(|v| (v[0], v[v.len() - 1]))
                .max_by(|a, b| (a.1 .0 - a.0 .0).total_cmp(&(b.1 .0 - b.0 .0)))?;
            let (s, e) = (first.1, last.1);
            let rss_allowed =
                s.rss_kb + RSS_SLACK_KB.max((s.rss_kb as f64 * RSS_SLACK_SHARE) as u64);
            Some(Flatness {
                name: name.to_string(),
                pid: s.pid,
                span_s: last.0 - first.0,
                processes,
                rss_start_kb: s.rss_kb,
                rss_end_kb: e.rss_kb,
                fds_start: s.fds,
                fds_end: e.fds,
                flat: e.rss_kb <= rss_allowed && e.fds <= s.fds + FD_SLACK,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(name: &str, pid: u32, rss_kb: u64, fds: u64) -> Reading {
        Reading {
            name: name.into(),
            pid,
            rss_kb,
            fds,
        }
    }

    #[test]
    fn the_longest_lived_process_is_judged() {
        let snaps = vec![
            (
                0.0,
                vec![r("fk", 1, 10_000, 12), r("supervisor", 2, 100_000, 30)],
            ),
            (
                5.0,
                vec![r("fk", 3, 10_000, 14), r("supervisor", 2, 105_000, 30)],
            ),
            (
                9.0,
                vec![r("fk", 3, 15_000, 14), r("supervisor", 2, 111_000, 33)],
            ),
        ];
        let f = compare(&snaps);
        assert_eq!(f[0].name, "fk");
        assert_eq!((f[0].pid, f[0].processes, f[0].span_s), (3, 2, 4.0));
        assert!(!f[0].flat, "5 MB more");
        assert!(!f[1].flat, "11 % more and 3 more descriptors");
        let f = compare(&snaps[..2]);
        assert!(f.iter().all(|f| f.flat), "{f:?}");
    }

    #[test]
    fn reads_our_own_process() {
        let me = std::process::id();
        let v = read_all(None, me);
        assert_eq!(v.len(), 1);
        assert!(v[0].rss_kb > 0 && v[0].fds > 0);
    }
}
