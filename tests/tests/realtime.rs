//! The one real-time schema honoured by a real stage (clearance-fk under the supervisor): its
//! `realtime` table in `[[supervisor.stages]]` reaches the process (CLEARANCE_REALTIME) and the
//! runtime applies it to the process itself: mlockall (VmLck in /proc/<pid>/status), the CPU set
//! and SCHED_FIFO on every thread (/proc/<pid>/task/*), or a refusal that is reported in the log
//! and, with `required = true`, ends the run with exit 6 instead of a restart loop.
//!
//! What the system permits decides what is expected, never the machine's load: mlockall with
//! CAP_IPC_LOCK (root) must lock; without it, the refusal must be logged. The refused case is
//! made on purpose by starting the supervisor with RLIMIT_MEMLOCK at 64 kB and CAP_IPC_LOCK
//! dropped from the bounding set (inherited by every stage).

use std::os::unix::process::CommandExt;
use std::time::Duration;

use clearance_e2e::{wait_until, HealthWatch, Run};
use clearance_messages::StageStatus;

const PUBLISHER: &str = env!("CARGO_BIN_EXE_clearance-e2e-mock-publisher");
const CAP_SYS_NICE: u32 = 23;
const CAP_IPC_LOCK: u32 = 14;
const SCHED_FIFO: u64 = 1;

/// The mock publisher as acquire and the real fk stage with `realtime`.
fn pipeline(realtime: &str) -> String {
    let fk = clearance_e2e::binary("clearance-fk").unwrap();
    format!(
        r#"
[supervisor]
tick_ms = 50
grace_ms = 2000

[[supervisor.stages]]
name = "acquire"
binary = "{PUBLISHER}"
ports = "acquire"
args = ["--rate-hz", "200"]
deadline_ms = 500
hop_budget_us = 100000

[[supervisor.stages]]
name = "fk"
binary = "{}"
deadline_ms = 500
hop_budget_us = 100000
restart = {{ mode = "on-failure", backoff_ms = 50, backoff_max_ms = 400, max_restarts = 3 }}
realtime = {realtime}
"#,
        fk.display()
    )
}

/// A line `key:` of /proc/<pid>/status (or of a task's), trimmed.
fn status_field(path: &str, key: &str) -> Option<String> {
    std::fs::read_to_string(path).ok()?.lines().find_map(|l| {
        l.strip_prefix(key)
            .and_then(|r| r.strip_prefix(':'))
            .map(|v| v.trim().to_owned())
    })
}

/// VmLck of `pid` in kB.
fn locked_kb(pid: u32) -> u64 {
    status_field(&format!("/proc/{pid}/status"), "VmLck")
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// Every thread of `pid`: (tid, Cpus_allowed_list, policy, rt_priority).
fn threads(pid: u32) -> Vec<(u32, String, u64, u64)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/task"))
        .into_iter()
        .flatten()
        .flatten()
    {
        let tid: u32 = e.file_name().to_string_lossy().parse().unwrap();
        let dir = format!("/proc/{pid}/task/{tid}");
        let cpus = status_field(&format!("{dir}/status"), "Cpus_allowed_list").unwrap_or_default();
        // /proc/<pid>/stat: fields after the command's ')', rt_priority the 40th, policy the
        // 41st of the whole line.
        let stat = std::fs::read_to_string(format!("{dir}/stat")).unwrap_or_default();
        let rest: Vec<&str> = stat
            .rsplit_once(')')
            .map(|(_, r)| r.split_whitespace().collect())
            .unwrap_or_default();
        let field = |n: usize| rest.get(n - 3).and_then(|v| v.parse().ok()).unwrap_or(0);
        out.push((tid, cpus, field(41), field(40)));
    }
    out
}

/// Whether this process has capability `cap` in its effective set (stages inherit it).
fn has_cap(cap: u32) -> bool {
    status_field("/proc/self/status", "CapEff")
        .and_then(|v| u64::from_str_radix(&v, 16).ok())
        .is_some_and(|bits| bits & (1 << cap) != 0)
}

/// The highest CPU this test may run on (pinning a child there is always permitted).
fn allowed_cpu() -> usize {
    // SAFETY: sched_getaffinity fills the set we own.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        assert_eq!(
            libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set),
            0
        );
        (0..libc::CPU_SETSIZE as usize)
            .rev()
            .find(|&c| libc::CPU_ISSET(c, &set))
            .unwrap()
    }
}

/// fk's pid once Health shows it Alive.
fn fk_pid(run: &Run) -> u32 {
    let health = HealthWatch::open(run).unwrap();
    let (h, _) = health
        .wait_for(Duration::from_secs(20), |h| {
            h.stage("fk")
                .is_some_and(|s| s.status() == Some(StageStatus::Alive) && s.pid != 0)
        })
        .unwrap_or_else(|e| panic!("{e}\n{}", run.logs()));
    h.stage("fk").unwrap().pid
}

fn stop(mut run: Run) {
    run.signal_supervisor(libc::SIGINT);
    let code = run.wait_supervisor(Duration::from_secs(20)).unwrap();
    assert_eq!(code, 0, "{}", run.logs());
    assert!(run.leftovers().is_empty(), "{:?}", run.leftovers());
}

#[test]
fn a_real_stage_locks_its_memory_and_runs_where_its_realtime_table_says() {
    let cpu = allowed_cpu();
    let mut run = Run::new(&pipeline(&format!(
        "{{ cpus = [{cpu}], fifo_priority = 10, mlockall = true }}"
    )))
    .unwrap();
    run.start_supervisor().unwrap();
    let pid = fk_pid(&run);

    // mlockall: locked, or (only where the system does not permit it) refused in the log.
    let locked = wait_until(Duration::from_secs(10), || locked_kb(pid) > 0);
    if has_cap(CAP_IPC_LOCK) {
        assert!(
            locked,
            "mlockall asked for and permitted, VmLck is 0\n{}",
            run.logs()
        );
    } else if !locked {
        assert!(
            run.logs()
                .contains("mlockall(MCL_CURRENT | MCL_FUTURE) refused"),
            "{}",
            run.logs()
        );
    }

    // The CPU set on every thread, and SCHED_FIFO 10 on every thread or its refusal reported.
    let tasks = threads(pid);
    assert!(!tasks.is_empty());
    for (tid, cpus, _, _) in &tasks {
        assert_eq!(cpus, &cpu.to_string(), "thread {tid} of fk: {tasks:?}");
    }
    let fifo = tasks
        .iter()
        .all(|(_, _, policy, prio)| *policy == SCHED_FIFO && *prio == 10);
    if !fifo {
        assert!(
            run.logs().contains("SCHED_FIFO priority 10 not applied"),
            "fk runs {tasks:?} without the refusal reported (CAP_SYS_NICE: {})\n{}",
            has_cap(CAP_SYS_NICE),
            run.logs()
        );
    }
    // The stage says what it applied.
    assert!(run.logs().contains("real-time settings"), "{}", run.logs());
    stop(run);
}

/// The supervisor started with RLIMIT_MEMLOCK at 64 kB and without CAP_IPC_LOCK (bounding set),
/// which its stages inherit: mlockall is refused.
fn start_without_memlock(run: &mut Run) {
    let mut cmd = run.supervisor_command().unwrap();
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: 64 * 1024,
                rlim_max: 64 * 1024,
            };
            if libc::setrlimit(libc::RLIMIT_MEMLOCK, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // Without CAP_SETPCAP (not root) this fails, and there is no CAP_IPC_LOCK to drop.
            libc::prctl(
                libc::PR_CAPBSET_DROP,
                CAP_IPC_LOCK as libc::c_ulong,
                0,
                0,
                0,
            );
            Ok(())
        });
    }
    run.set_supervisor(cmd.spawn().unwrap());
}

#[test]
fn a_refused_mlockall_is_a_warning_and_the_stage_runs_on() {
    let mut run = Run::new(&pipeline("{ mlockall = true }")).unwrap();
    start_without_memlock(&mut run);
    let pid = fk_pid(&run);
    assert!(
        wait_until(Duration::from_secs(10), || run
            .logs()
            .contains("mlockall(MCL_CURRENT | MCL_FUTURE) refused")),
        "{}",
        run.logs()
    );
    assert!(
        run.logs().contains("running on without it"),
        "{}",
        run.logs()
    );
    assert_eq!(locked_kb(pid), 0);
    stop(run);
}

#[test]
fn a_required_mlockall_refused_ends_the_run_with_exit_6_not_a_restart_loop() {
    let mut run = Run::new(&pipeline("{ mlockall = true, required = true }")).unwrap();
    start_without_memlock(&mut run);
    let code = run.wait_supervisor(Duration::from_secs(30)).unwrap();
    assert_eq!(code, 6, "{}", run.logs());
    let s = run.summary().unwrap();
    assert_eq!(s["stop_reason"], "realtime_refused", "{s:#}");
    assert_eq!(s["gave_up"], "fk", "{s:#}");
    let fk = &s["stages"][1];
    assert_eq!(fk["restarts"], 0, "{s:#}");
    assert_eq!(fk["last_exit"], "exit status 77", "{s:#}");
    let logs = run.logs();
    assert!(
        logs.contains("mlockall(MCL_CURRENT | MCL_FUTURE) refused")
            && logs.contains("required real-time settings refused"),
        "{logs}"
    );
    assert!(run.leftovers().is_empty(), "{:?}", run.leftovers());
}

#[test]
fn a_stage_run_alone_honours_clearance_realtime_and_a_required_refusal_is_exit_77() {
    let prefix = format!("rtalone{}_", std::process::id());
    let dir = std::env::temp_dir().join(format!("clearance-{prefix}"));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("pipeline.toml");
    std::fs::write(
        &config,
        format!(
            "[isolation]\nprefix = \"{prefix}\"\nroot = \"{}\"\n",
            dir.join("iox").display()
        ),
    )
    .unwrap();
    let mut cmd = std::process::Command::new(clearance_e2e::binary("clearance-fk").unwrap());
    cmd.arg("--config")
        .arg(&config)
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .env("CLEARANCE_REALTIME", "{ mlockall = true, required = true }")
        .stderr(std::process::Stdio::piped());
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: 64 * 1024,
                rlim_max: 64 * 1024,
            };
            libc::setrlimit(libc::RLIMIT_MEMLOCK, &lim);
            libc::prctl(
                libc::PR_CAPBSET_DROP,
                CAP_IPC_LOCK as libc::c_ulong,
                0,
                0,
                0,
            );
            Ok(())
        });
    }
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(77), "{err}");
    assert!(
        err.contains("mlockall(MCL_CURRENT | MCL_FUTURE) refused"),
        "{err}"
    );
    // A malformed variable is the same refusal, named.
    let out = std::process::Command::new(clearance_e2e::binary("clearance-fk").unwrap())
        .arg("--config")
        .arg(&config)
        .env_remove("CLEARANCE_IOX_PREFIX")
        .env_remove("CLEARANCE_IOX_ROOT")
        .env("CLEARANCE_REALTIME", "{ mlockal = true }")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(77), "{err}");
    assert!(err.contains("mlockal"), "{err}");
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .collect();
    for f in &left {
        let _ = std::fs::remove_file(f);
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(left.is_empty(), "{left:?}");
}
