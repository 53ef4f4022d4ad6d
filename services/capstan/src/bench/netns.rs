//! Two machines on one: network namespaces "sbc" and "console" joined by
//! a veth pair, with addresses of their own, made for one run and removed
//! after it (with whatever still runs in them). Root only.

use anyhow::{bail, Context, Result};
use std::os::fd::AsRawFd;
use std::process::Command;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Sbc,
    Console,
}

pub struct Link {
    pub sbc: String,
    pub console: String,
    pub sbc_if: String,
    pub console_if: String,
    pub sbc_ip: String,
    pub console_ip: String,
}

/// Runs `ip ARGS` (or another tool), its stderr in the error.
pub fn run(tool: &str, args: &[&str]) -> Result<()> {
    let out = Command::new(tool)
        .args(args)
        .output()
        .with_context(|| format!("running {tool} (is iproute2/iptables installed?)"))?;
    if !out.status.success() {
        bail!(
            "{tool} {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

impl Link {
    /// Makes the namespaces and the veth pair, numbered by `tag` so that
    /// runs side by side do not meet.
    pub fn create(tag: u32) -> Result<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            bail!("the two-machine set-up makes network namespaces: run as root");
        }
        let octet = tag % 250 + 1;
        let link = Self {
            sbc: format!("capstan-sbc-{tag}"),
            console: format!("capstan-console-{tag}"),
            sbc_if: format!("csbc{tag}"),
            console_if: format!("ccon{tag}"),
            sbc_ip: format!("10.231.{octet}.1"),
            console_ip: format!("10.231.{octet}.2"),
        };
        run("ip", &["netns", "add", &link.sbc])?;
        run("ip", &["netns", "add", &link.console])?;
        let l = &link;
        run(
            "ip",
            &[
                "link",
                "add",
                &l.sbc_if,
                "netns",
                &l.sbc,
                "type",
                "veth",
                "peer",
                "name",
                &l.console_if,
                "netns",
                &l.console,
            ],
        )?;
        for (ns, dev, ip) in [
            (&l.sbc, &l.sbc_if, &l.sbc_ip),
            (&l.console, &l.console_if, &l.console_ip),
        ] {
            run(
                "ip",
                &["-n", ns, "addr", "add", &format!("{ip}/30"), "dev", dev],
            )?;
            run("ip", &["-n", ns, "link", "set", dev, "up"])?;
            run("ip", &["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(link)
    }

    fn name(&self, side: Side) -> &str {
        match side {
            Side::Sbc => &self.sbc,
            Side::Console => &self.console,
        }
    }

    /// Moves the calling thread into `side`'s network (what it and the
    /// threads and processes it starts from then on connect through).
    pub fn enter(&self, side: Side) -> Result<()> {
        enter(&self.path(side))
    }

    pub fn path(&self, side: Side) -> String {
        format!("/run/netns/{}", self.name(side))
    }

    /// Cuts the link (its SBC end down), or mends it.
    pub fn cut(&self, cut: bool) -> Result<()> {
        run(
            "ip",
            &[
                "-n",
                &self.sbc,
                "link",
                "set",
                &self.sbc_if,
                if cut { "down" } else { "up" },
            ],
        )
    }

    /// The SBC's end loses `loss` of its packets each way and hands the
    /// rest to NFQUEUE `queue` (where [`super::netem::Delay`] holds them).
    pub fn impair(&self, loss: f64, queue: u16) -> Result<()> {
        let p = format!("{loss}");
        let q = queue.to_string();
        for (chain, dir) in [("INPUT", "-i"), ("OUTPUT", "-o")] {
            let base = [
                "netns",
                "exec",
                &self.sbc,
                "iptables",
                "-A",
                chain,
                dir,
                &self.sbc_if,
            ];
            run(
                "ip",
                &[
                    &base[..],
                    &[
                        "-m",
                        "statistic",
                        "--mode",
                        "random",
                        "--probability",
                        &p,
                        "-j",
                        "DROP",
                    ],
                ]
                .concat(),
            )?;
            run(
                "ip",
                &[&base[..], &["-j", "NFQUEUE", "--queue-num", &q]].concat(),
            )?;
        }
        Ok(())
    }

    pub fn mend(&self) -> Result<()> {
        for chain in ["INPUT", "OUTPUT"] {
            run("ip", &["netns", "exec", &self.sbc, "iptables", "-F", chain])?;
        }
        Ok(())
    }
}

/// Moves the calling thread into the network namespace at `path`.
pub fn enter(path: &str) -> Result<()> {
    let ns = std::fs::File::open(path).with_context(|| format!("opening {path}"))?;
    // SAFETY: a valid namespace descriptor; only this thread moves.
    if unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) } != 0 {
        return Err(std::io::Error::last_os_error()).with_context(|| format!("entering {path}"));
    }
    Ok(())
}

impl Drop for Link {
    fn drop(&mut self) {
        for ns in [&self.sbc, &self.console] {
            if let Ok(out) = Command::new("ip").args(["netns", "pids", ns]).output() {
                let own = std::process::id();
                let pids = String::from_utf8_lossy(&out.stdout)
                    .split_whitespace()
                    .filter_map(|p| p.parse::<u32>().ok())
                    // This process may be in one of them: not itself.
                    .filter(|&p| p != own)
                    .collect::<Vec<_>>();
                for pid in pids {
                    // SAFETY: signalling a process of this run's namespace.
                    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
                }
            }
            // The veth pair goes with its namespaces.
            let _ = run("ip", &["netns", "del", ns]);
        }
    }
}
