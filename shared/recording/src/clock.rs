//! Wall-clock helpers: file names and the offset that maps the pipeline's CLOCK_MONOTONIC stamps
//! (the MCAP log times) onto UTC.

/// CLOCK_REALTIME now, ns since the Unix epoch.
pub fn realtime_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// CLOCK_REALTIME minus CLOCK_MONOTONIC, ns: add it to a log time for UTC.
pub fn realtime_minus_monotonic_ns() -> i128 {
    realtime_ns() as i128 - clearance_messages::monotonic_ns() as i128
}

/// `YYYYMMDDTHHMMSSZ` of a Unix time in ns.
pub fn utc_stamp(t_ns: u64) -> String {
    let secs = t_ns / 1_000_000_000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_stamps() {
        assert_eq!(super::utc_stamp(0), "19700101T000000Z");
        // 2026-12-15 02:31:45 UTC
        assert_eq!(
            super::utc_stamp(1_797_301_905 * 1_000_000_000),
            "20261215T023145Z"
        );
        assert_eq!(
            super::utc_stamp(951_782_400 * 1_000_000_000),
            "20000229T000000Z"
        );
    }
}
