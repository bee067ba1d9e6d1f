//! The one real-time schema of the pipeline: a process's `realtime` table.
//!
//! ```toml
//! [supervisor]
//! realtime = { fifo_priority = 30, cpus = [0] }      # the supervisor's own
//!
//! [[supervisor.stages]]
//! name = "fk"
//! realtime = { fifo_priority = 51, cpus = [1], mlockall = true, required = false }
//! ```
//!
//! Written once per process in the file, in the supervisor's stage list, where the whole
//! placement of the pipeline (which CPU, which priority along the path) is read in one place.
//! The supervisor hands a stage its table in the environment ([`ENV`], the same inline-table
//! syntax) and the stage applies it to itself through the runtime (clearance-runtime
//! `realtime`): SCHED_FIFO and the CPU set on every thread of the process, and
//! `mlockall(MCL_CURRENT | MCL_FUTURE)`, which does not survive exec and so can only be the
//! process's own. A setting the system refuses is a warning (the stage runs with normal
//! scheduling), or with `required = true` an error: the stage exits with
//! [`EXIT_REFUSED`] and the supervisor ends the run (exit 6) instead of restarting it.
//!
//! The keys of an earlier schema in the stages' own tables (`realtime_priority`, `cpu`,
//! `realtime_cpu`, `lock_memory`) are errors naming their replacement ([`retired`]).

use serde::{Deserialize, Serialize};

use crate::Invalid;

/// The environment variable that carries a stage's `realtime` table (an inline TOML table:
/// `{ fifo_priority = 51, cpus = [1], mlockall = true }`); set by the supervisor, or by hand
/// for a stage run on its own.
pub const ENV: &str = "CLEARANCE_REALTIME";

/// Exit status of a stage whose `required` real-time settings the system refused (EX_NOPERM of
/// sysexits.h): restarting it cannot help, so the supervisor does not.
pub const EXIT_REFUSED: i32 = 77;

/// The highest CPU number accepted (the kernel's default CPU_SETSIZE is 1024).
pub const MAX_CPU: usize = 1023;

/// A process's real-time settings; every one is opt-in.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct Realtime {
    /// SCHED_FIFO priority (1..=99) of every thread; absent: normal scheduling.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fifo_priority: Option<i32>,
    /// The CPUs every thread may run on; empty: no pinning.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cpus: Vec<usize>,
    /// Lock every page of the process, current and future (mlockall MCL_CURRENT | MCL_FUTURE).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mlockall: bool,
    /// A setting the system refuses is an error (exit [`EXIT_REFUSED`]), not a warning.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub required: bool,
}

impl Realtime {
    /// Nothing asked for.
    pub fn is_off(&self) -> bool {
        self.fifo_priority.is_none() && self.cpus.is_empty() && !self.mlockall
    }

    /// The values that cannot work; `key` names the table in the error (`realtime`).
    pub fn verify(&self, key: &str) -> Result<(), Invalid> {
        if let Some(p) = self.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(Invalid::new(
                    format!("{key}.fifo_priority"),
                    format!("{p} is outside 1..=99"),
                ));
            }
        }
        for (i, &cpu) in self.cpus.iter().enumerate() {
            if cpu > MAX_CPU {
                return Err(Invalid::new(
                    format!("{key}.cpus[{i}]"),
                    format!("CPU {cpu} is beyond {MAX_CPU}"),
                ));
            }
            if self.cpus[..i].contains(&cpu) {
                return Err(Invalid::new(
                    format!("{key}.cpus[{i}]"),
                    format!("CPU {cpu} is listed twice"),
                ));
            }
        }
        if self.required && self.is_off() {
            return Err(Invalid::new(
                format!("{key}.required"),
                "required = true but no setting is asked for (fifo_priority, cpus, mlockall)",
            ));
        }
        Ok(())
    }

    /// The inline-table text of [`ENV`]: `{ fifo_priority = 51, cpus = [1], mlockall = true }`.
    pub fn to_inline(&self) -> String {
        let mut parts = Vec::new();
        if let Some(p) = self.fifo_priority {
            parts.push(format!("fifo_priority = {p}"));
        }
        if !self.cpus.is_empty() {
            let cpus: Vec<String> = self.cpus.iter().map(usize::to_string).collect();
            parts.push(format!("cpus = [{}]", cpus.join(", ")));
        }
        if self.mlockall {
            parts.push("mlockall = true".into());
        }
        if self.required {
            parts.push("required = true".into());
        }
        if parts.is_empty() {
            "{}".into()
        } else {
            format!("{{ {} }}", parts.join(", "))
        }
    }

    /// Parses the text of [`ENV`] strictly (the same keys and checks as the file).
    pub fn from_inline(text: &str) -> Result<Self, String> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Wrap {
            realtime: Realtime,
        }
        let wrap: Wrap = toml::from_str(&format!("realtime = {}", text.trim()))
            .map_err(|e| format!("{ENV}={text:?}: {}", e.message().trim()))?;
        wrap.realtime
            .verify("realtime")
            .map_err(|e| format!("{ENV}={text:?}: {e}"))?;
        Ok(wrap.realtime)
    }
}

/// A key of the earlier real-time schema: what replaces it, for the error that names it.
pub fn retired(key: &str) -> Option<&'static str> {
    Some(match key {
        "realtime_priority" => "realtime = { fifo_priority = N }",
        "cpu" | "realtime_cpu" => "realtime = { cpus = [N] }",
        "lock_memory" => "realtime = { mlockall = true }",
        _ => return None,
    })
}

/// The message of a retired key (its replacement goes in the suggestion).
pub const RETIRED_MESSAGE: &str = "retired real-time key: a process's real-time settings are its \
     `realtime` table in its [[supervisor.stages]] entry (docs/pipeline.md, real-time settings)";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inline_text_round_trips_and_is_strict() {
        let rt = Realtime {
            fifo_priority: Some(51),
            cpus: vec![1, 3],
            mlockall: true,
            required: true,
        };
        assert_eq!(
            rt.to_inline(),
            "{ fifo_priority = 51, cpus = [1, 3], mlockall = true, required = true }"
        );
        assert_eq!(Realtime::from_inline(&rt.to_inline()).unwrap(), rt);
        assert_eq!(Realtime::default().to_inline(), "{}");
        assert_eq!(Realtime::from_inline("{}").unwrap(), Realtime::default());
        let e = Realtime::from_inline("{ mlockal = true }").unwrap_err();
        assert!(e.contains("mlockal") && e.contains(ENV), "{e}");
        let e = Realtime::from_inline("{ fifo_priority = 120 }").unwrap_err();
        assert!(e.contains("fifo_priority") && e.contains("1..=99"), "{e}");
    }

    #[test]
    fn values_that_cannot_work_are_named() {
        let check = |rt: Realtime| rt.verify("realtime").unwrap_err().to_string();
        let e = check(Realtime {
            fifo_priority: Some(0),
            ..Realtime::default()
        });
        assert!(e.starts_with("realtime.fifo_priority"), "{e}");
        let e = check(Realtime {
            cpus: vec![1, 1],
            ..Realtime::default()
        });
        assert!(
            e.starts_with("realtime.cpus[1]") && e.contains("twice"),
            "{e}"
        );
        let e = check(Realtime {
            cpus: vec![4096],
            ..Realtime::default()
        });
        assert!(e.contains("4096"), "{e}");
        let e = check(Realtime {
            required: true,
            ..Realtime::default()
        });
        assert!(e.starts_with("realtime.required"), "{e}");
        assert!(Realtime::default().verify("realtime").is_ok());
    }

    #[test]
    fn retired_keys_name_their_replacement() {
        assert_eq!(
            retired("realtime_priority"),
            Some("realtime = { fifo_priority = N }")
        );
        assert_eq!(retired("cpu"), Some("realtime = { cpus = [N] }"));
        assert_eq!(retired("realtime_cpu"), Some("realtime = { cpus = [N] }"));
        assert_eq!(
            retired("lock_memory"),
            Some("realtime = { mlockall = true }")
        );
        assert_eq!(retired("tick_ms"), None);
    }
}
