//! The system as one description: its processes in start order, what each
//! does, and the services each one opens. `capstan up` starts from it,
//! `capstan status` reports against it, the tests and the deployment check
//! by it, and the README's picture is drawn from it ([`mermaid`]).

use crate::service::*;

/// One process of the system.
#[derive(Debug, Clone, Copy)]
pub struct Process {
    /// Its binary and node name (under systemd, `capstan-<name>.service`).
    pub name: &'static str,
    pub does: &'static str,
    /// Topics it publishes, events it notifies, services it serves.
    pub writes: &'static [&'static str],
    /// Topics it subscribes to, events it waits on, services it calls.
    pub reads: &'static [&'static str],
    /// Part of the calibration bench's layout (the rig's side only).
    pub on_bench: bool,
    /// Only the simulated rig runs it.
    pub simulated_only: bool,
    /// Started only when asked for: the system is whole without it.
    pub optional: bool,
}

/// The processes, in the order they start (each needs only those before).
pub const PROCESSES: [Process; 10] = [
    Process {
        name: "rig-sim",
        does: "the simulated endoscope rig: truth plant, board on a pseudo-terminal, IMU register maps",
        writes: &[TRUTH.name, BENCH_READING.name, SIM_I2C.name, SIM_FAULT.name],
        reads: &[SIM_I2C_REQUEST.name, EXPERIMENT_RUN.name],
        on_bench: true,
        simulated_only: true,
        optional: false,
    },
    Process {
        name: "motor-io",
        does: "the motor board over RS-232: limits, slew, watchdog, the lease",
        writes: &[MOTOR_STATE.name, MOTOR_STATE_READY.name, MOTOR_LEASE.name],
        reads: &[MOTOR_COMMAND.name, MOTOR_COMMAND_READY.name],
        on_bench: true,
        simulated_only: false,
        optional: false,
    },
    Process {
        name: "ads",
        does: "the MPU-9250 modules over I2C, fused into the tube's shape",
        writes: &[ADS_SHAPE.name, ADS_IMU.name, SIM_I2C_REQUEST.name],
        reads: &[SIM_I2C.name],
        on_bench: true,
        simulated_only: false,
        optional: false,
    },
    Process {
        name: "change-detector",
        does: "configuration changes of Phi_L",
        writes: &[CONFIG_STATE.name, CONFIG_CHANGE.name],
        reads: &[ADS_SHAPE.name],
        on_bench: false,
        simulated_only: false,
        optional: false,
    },
    Process {
        name: "reference",
        does: "the desired tip displacement per DOF: generated, or the operator's while teleop holds the lease",
        writes: &[REFERENCE.name, REFERENCE_LEASE.name],
        reads: &[
            EXPERIMENT_RUN.name,
            OPERATOR_REFERENCE.name,
            OPERATOR_REFERENCE_READY.name,
        ],
        on_bench: false,
        simulated_only: false,
        optional: false,
    },
    Process {
        name: "teleop",
        does: "the master device's input as the operator's reference: CRTK states, deadman, clutch",
        writes: &[
            OPERATOR_REFERENCE.name,
            OPERATOR_REFERENCE_READY.name,
            TELEOP_STATE.name,
            TELEOP_COMMAND.name,
        ],
        reads: &[REFERENCE.name, REFERENCE_LEASE.name],
        on_bench: false,
        simulated_only: false,
        optional: false,
    },
    Process {
        name: "logger",
        does: "every topic to MCAP",
        writes: &[],
        reads: TOPICS,
        on_bench: false,
        simulated_only: false,
        optional: false,
    },
    Process {
        name: "controller",
        does: "one of the four schemes, hot-swappable",
        writes: &[
            MOTOR_COMMAND.name,
            MOTOR_COMMAND_READY.name,
            CONTROLLER_STATUS.name,
            CONTROLLER_SWITCH.name,
        ],
        reads: &[
            MOTOR_STATE.name,
            MOTOR_STATE_READY.name,
            MOTOR_LEASE.name,
            ADS_SHAPE.name,
            CONFIG_STATE.name,
            REFERENCE.name,
            MOTOR_COMMAND.name,
        ],
        on_bench: false,
        simulated_only: false,
        optional: false,
    },
    Process {
        name: "gateway",
        does: "the system on the network (zenoh, mutual TLS): telemetry out, a console's input and commands in",
        writes: &[],
        reads: &[
            MOTOR_STATE.name,
            MOTOR_STATE_READY.name,
            REFERENCE.name,
            ADS_SHAPE.name,
            CONFIG_STATE.name,
            CONTROLLER_STATUS.name,
            TELEOP_STATE.name,
            TRUTH.name,
            TELEOP_COMMAND.name,
            CONTROLLER_SWITCH.name,
        ],
        on_bench: false,
        simulated_only: false,
        optional: true,
    },
    Process {
        name: "viz",
        does: "the live view for Foxglove (WebSocket): plots, a 3D scene, state, a log; the operator's actions as services",
        writes: &[],
        reads: &[
            MOTOR_STATE.name,
            REFERENCE.name,
            ADS_SHAPE.name,
            CONFIG_STATE.name,
            CONTROLLER_STATUS.name,
            TELEOP_STATE.name,
            TRUTH.name,
            TELEOP_COMMAND.name,
            CONTROLLER_SWITCH.name,
        ],
        on_bench: false,
        simulated_only: false,
        optional: true,
    },
];

/// The command-line tool, which no one starts with the system: it starts
/// the experiment's runs, switches schemes and injects faults.
pub const CLI: Process = Process {
    name: "capstan",
    does: "the operator's and the experimenter's commands",
    writes: &[EXPERIMENT_RUN.name],
    reads: &[
        CONTROLLER_SWITCH.name,
        SIM_FAULT.name,
        CONTROLLER_STATUS.name,
        TELEOP_COMMAND.name,
    ],
    on_bench: false,
    simulated_only: false,
    optional: false,
};

/// The names of [`PROCESSES`], in start order.
pub fn process_names() -> impl DoubleEndedIterator<Item = &'static str> {
    PROCESSES.iter().map(|p| p.name)
}

/// The names of the processes every running system has (not the
/// [`Process::optional`] ones), in start order.
pub fn essential_names() -> impl DoubleEndedIterator<Item = &'static str> {
    PROCESSES.iter().filter(|p| !p.optional).map(|p| p.name)
}

/// The process named `name`.
pub fn process(name: &str) -> Option<&'static Process> {
    PROCESSES.iter().find(|p| p.name == name)
}

/// A service's name without the system's `capstan/` prefix.
fn short(service: &str) -> &str {
    service.strip_prefix("capstan/").unwrap_or(service)
}

/// The processes and the services between them as a mermaid flowchart: the
/// picture in the README. Topics are solid arrows from publisher to
/// subscriber, request-response services dotted from client to server;
/// events go with the topics they announce. The logger, which reads every
/// topic, gets an edge only from a topic nobody else reads.
pub fn mermaid() -> String {
    let all: Vec<&Process> = PROCESSES.iter().chain([&CLI]).collect();
    let mut out = String::from("flowchart LR\n");
    for p in &all {
        out.push_str(&format!("  {}[\"{}\"]\n", id(p.name), p.name));
    }
    for topic in TOPICS {
        let writers = all.iter().filter(|p| p.writes.contains(topic));
        for w in writers {
            let readers = all
                .iter()
                .filter(|p| p.name != "logger" && p.name != w.name && p.reads.contains(topic));
            let mut any = false;
            for r in readers {
                out.push_str(&format!(
                    "  {} -- {} --> {}\n",
                    id(w.name),
                    short(topic),
                    id(r.name)
                ));
                any = true;
            }
            if !any {
                out.push_str(&format!(
                    "  {} -- {} --> logger\n",
                    id(w.name),
                    short(topic)
                ));
            }
        }
    }
    for service in REQUEST_RESPONSE {
        let servers = all.iter().filter(|p| p.writes.contains(&service));
        for server in servers {
            for client in all.iter().filter(|p| p.reads.contains(&service)) {
                out.push_str(&format!(
                    "  {} -. {} .-> {}\n",
                    id(client.name),
                    short(service),
                    id(server.name)
                ));
            }
        }
    }
    out
}

/// The request-response services, drawn dotted from client to server.
const REQUEST_RESPONSE: [&str; 6] = [
    MOTOR_LEASE.name,
    CONTROLLER_SWITCH.name,
    SIM_I2C.name,
    SIM_FAULT.name,
    REFERENCE_LEASE.name,
    TELEOP_COMMAND.name,
];

/// The processes as a markdown table, in start order: the README's.
pub fn table() -> String {
    let mut out = String::from("| process | does |\n| --- | --- |\n");
    for p in PROCESSES.iter().chain([&CLI]) {
        out.push_str(&format!("| `{}` | {} |\n", p.name, p.does));
    }
    out
}

/// What the README shows of the graph, between its markers: the picture
/// and the table (`capstan graph` prints it).
pub fn readme_section() -> String {
    format!("```mermaid\n{}```\n\n{}", mermaid(), table())
}

fn id(name: &str) -> String {
    name.replace('-', "_")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_service_has_a_writer_and_every_read_has_a_writer() {
        let all: Vec<&Process> = PROCESSES.iter().chain([&CLI]).collect();
        for p in &all {
            for read in p.reads {
                assert!(
                    all.iter().any(|w| w.writes.contains(read)),
                    "{} reads {read}, which no process writes",
                    p.name
                );
            }
        }
        for topic in TOPICS {
            assert!(
                all.iter().any(|w| w.writes.contains(topic)),
                "{topic} has no writer"
            );
        }
    }
}
