//! Optional real-time setup from a service's config: `SCHED_FIFO` with a
//! priority, pinning to one CPU, and locking memory so the loop never
//! page-faults. Each step fails with an error that says which and why.

use serde::Deserialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Realtime {
    /// `SCHED_FIFO` priority, 1-99.
    pub fifo_priority: Option<u8>,
    /// The CPU to pin the service to.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    #[serde(default)]
    pub lock_memory: bool,
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RealtimeError {
    #[error("realtime.fifo_priority = {0}: expected 1-99")]
    BadPriority(u8),
    #[error("realtime.cpu = {cpu}: this machine has CPUs 0-{last}")]
    BadCpu { cpu: usize, last: usize },
    #[error("realtime: {what} failed: {errno}")]
    Os { what: &'static str, errno: String },
}

fn os_error(what: &'static str) -> RealtimeError {
    RealtimeError::Os {
        what,
        errno: std::io::Error::last_os_error().to_string(),
    }
}

impl Realtime {
    pub fn validate(&self) -> Result<(), RealtimeError> {
        if let Some(p) = self.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(RealtimeError::BadPriority(p));
            }
        }
        if let Some(cpu) = self.cpu {
            let n = std::thread::available_parallelism().map_or(1, |n| n.get());
            if cpu >= n {
                return Err(RealtimeError::BadCpu { cpu, last: n - 1 });
            }
        }
        Ok(())
    }

    /// Applies the settings to the calling process.
    pub fn apply(&self) -> Result<(), RealtimeError> {
        self.validate()?;
        if self.lock_memory {
            // SAFETY: plain syscall with constant flags.
            if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
                return Err(os_error("mlockall"));
            }
        }
        if let Some(cpu) = self.cpu {
            // SAFETY: the set is zeroed, then one valid CPU index is set.
            let ok = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if ok != 0 {
                return Err(os_error("sched_setaffinity"));
            }
        }
        if let Some(priority) = self.fifo_priority {
            let param = libc::sched_param {
                sched_priority: i32::from(priority),
            };
            // SAFETY: valid policy and parameter for the calling process.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
                return Err(os_error("sched_setscheduler(SCHED_FIFO)"));
            }
        }
        Ok(())
    }
}
