//! Permanent errors of the hardware source (acquire's `kortex` backend): refusals that retrying
//! does not cure — the arm refuses the login (wrong credentials), the host name does not
//! resolve, the device does not speak the protocol (wrong firmware). They are a state of their
//! own, not a data fault: acquire sets them in `ArmState::source_errors` while they last, the
//! supervisor carries the source stage's in `StageHealth::source_errors` (with the
//! `SOURCE_REFUSED` fault bit), and the status line and the supervisor's summary say them in
//! words. Bits: one byte each for arm 1, arm 2 and the tracker (bytes 0, 1, 2), a nibble each for
//! arms 3 and 4 (byte 3: bits 24.. and 28..), one bit per kind.

/// The device a permanent error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    Arm1 = 0,
    Arm2 = 1,
    Tracker = 2,
    Arm3 = 3,
    Arm4 = 4,
}

impl Device {
    pub const ALL: [Device; 5] = [
        Device::Arm1,
        Device::Arm2,
        Device::Arm3,
        Device::Arm4,
        Device::Tracker,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Device::Arm1 => "arm 1",
            Device::Arm2 => "arm 2",
            Device::Arm3 => "arm 3",
            Device::Arm4 => "arm 4",
            Device::Tracker => "tracker",
        }
    }

    /// Arm `i` (0 = robot 1; beyond arm 4 is arm 4: the messages carry four).
    pub fn arm(i: usize) -> Device {
        match i {
            0 => Device::Arm1,
            1 => Device::Arm2,
            2 => Device::Arm3,
            _ => Device::Arm4,
        }
    }

    /// The position of the device's bits (the tracker's byte stays where two-arm builds put it).
    pub const fn shift(self) -> u32 {
        match self {
            Device::Arm1 => 0,
            Device::Arm2 => 8,
            Device::Tracker => 16,
            Device::Arm3 => 24,
            Device::Arm4 => 28,
        }
    }
}

/// What is wrong, permanently.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The device refused the login: wrong user name or password.
    AuthRefused = 1 << 0,
    /// The configured host name does not resolve.
    UnknownHost = 1 << 1,
    /// The device answers, but not in the protocol version or command set we speak.
    WrongFirmware = 1 << 2,
}

impl Kind {
    pub const ALL: [Kind; 3] = [Kind::AuthRefused, Kind::UnknownHost, Kind::WrongFirmware];

    pub fn words(self) -> &'static str {
        match self {
            Kind::AuthRefused => "login refused (check the credentials)",
            Kind::UnknownHost => "unknown host (check the address)",
            Kind::WrongFirmware => "unsupported firmware (protocol mismatch)",
        }
    }
}

/// The bit of `kind` on `device`.
pub const fn bit(device: Device, kind: Kind) -> u32 {
    (kind as u32) << device.shift()
}

/// The errors of `bits` in words, e.g. "arm 1: login refused (check the credentials)";
/// None when there is none.
pub fn describe(bits: u32) -> Option<String> {
    let parts: Vec<String> = Device::ALL
        .iter()
        .flat_map(|&d| {
            Kind::ALL
                .iter()
                .filter(move |&&k| bits & bit(d, k) != 0)
                .map(move |k| format!("{}: {}", d.name(), k.words()))
        })
        .collect();
    (!parts.is_empty()).then(|| parts.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_are_distinct_and_described_in_words() {
        let mut all = 0u32;
        for d in Device::ALL {
            for k in Kind::ALL {
                assert_eq!(all & bit(d, k), 0);
                all |= bit(d, k);
            }
        }
        assert_eq!(all.count_ones(), 15);
        assert_eq!(describe(0), None);
        assert_eq!(
            describe(bit(Device::Arm2, Kind::AuthRefused) | bit(Device::Tracker, Kind::UnknownHost))
                .unwrap(),
            "arm 2: login refused (check the credentials); tracker: unknown host (check the address)"
        );
        assert_eq!(
            describe(bit(Device::Arm3, Kind::AuthRefused) | bit(Device::Arm4, Kind::WrongFirmware))
                .unwrap(),
            "arm 3: login refused (check the credentials); arm 4: unsupported firmware (protocol mismatch)"
        );
        assert_eq!(Device::Tracker.shift(), 8 * Device::Tracker as u32);
    }
}
