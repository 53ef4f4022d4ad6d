//! The operating states of CRTK (the Collaborative Robotics Toolkit the
//! dVRK follows), and how the operator's commands move between them.

/// Where teleoperation stands. The tip moves only while ENABLED with the
/// deadman held and the clutch released.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OperatingState {
    /// Not driving: the operator has not enabled, or disabled.
    #[default]
    Disabled,
    Enabled,
    /// Enabled, but the input went stale: the tip holds until the operator
    /// grasps the deadman anew or enables again.
    Paused,
    /// The device is gone (a read error or end of file): the tip holds,
    /// and only an explicit enable after the device returns moves it.
    Fault,
}

/// What the operator asks for (`capstan teleop enable|disable`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    Enable,
    Disable,
}

/// A command that cannot be carried out in the present state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    #[error("the master device is gone: reconnect it, then enable")]
    DeviceGone,
}

impl OperatingState {
    /// The CRTK name, as published and logged.
    pub fn crtk(self) -> &'static str {
        match self {
            Self::Disabled => "DISABLED",
            Self::Enabled => "ENABLED",
            Self::Paused => "PAUSED",
            Self::Fault => "FAULT",
        }
    }

    /// The code `teleop/state` and `teleop/command` carry (`msgs::TeleopState::state`).
    pub fn code(self) -> u8 {
        match self {
            Self::Disabled => 0,
            Self::Enabled => 1,
            Self::Paused => 2,
            Self::Fault => 3,
        }
    }

    /// The state a code names, if any.
    pub fn from_code(code: u8) -> Option<Self> {
        [Self::Disabled, Self::Enabled, Self::Paused, Self::Fault]
            .into_iter()
            .find(|s| s.code() == code)
    }

    /// The state after `command`.
    pub fn on(self, command: Command) -> Result<Self, Refused> {
        match (self, command) {
            (Self::Fault, Command::Enable) => Err(Refused::DeviceGone),
            (Self::Fault, Command::Disable) => Ok(Self::Fault),
            (_, Command::Enable) => Ok(Self::Enabled),
            (_, Command::Disable) => Ok(Self::Disabled),
        }
    }

    /// The state after the device went away.
    pub fn device_lost(self) -> Self {
        Self::Fault
    }

    /// The state after the device came back: DISABLED from FAULT, so that
    /// nothing moves until the operator enables.
    pub fn device_back(self) -> Self {
        match self {
            Self::Fault => Self::Disabled,
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use OperatingState::*;

    #[test]
    fn a_device_that_returns_needs_an_explicit_enable() {
        let s = Enabled.device_lost();
        assert_eq!(s, Fault);
        assert_eq!(s.on(Command::Enable), Err(Refused::DeviceGone));
        let s = s.device_back();
        assert_eq!(s, Disabled);
        assert_eq!(s.on(Command::Enable), Ok(Enabled));
        assert_eq!(Paused.on(Command::Enable), Ok(Enabled));
        assert_eq!(Paused.on(Command::Disable), Ok(Disabled));
        assert_eq!(Enabled.device_back(), Enabled);
    }

    #[test]
    fn codes_name_each_state_once() {
        for s in [Disabled, Enabled, Paused, Fault] {
            assert_eq!(OperatingState::from_code(s.code()), Some(s));
        }
        assert_eq!(OperatingState::from_code(4), None);
    }
}
