//! `capstan certs`: the system's own certificate authority and the
//! certificates its machines carry across the network edge. The SBC's
//! names the addresses consoles dial (checked on connect); a console's or
//! a monitor's names only who it is (its common name, which the gateway's
//! access control lists for the consoles that may command).

use anyhow::{bail, Context, Result};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Subcommand)]
pub enum CertsCommand {
    /// Make the system's CA: DIR/ca.pem (give it to every machine) and
    /// DIR/ca.key (keep it off the network).
    Ca {
        #[arg(long, default_value = "certs")]
        dir: PathBuf,
        /// Valid for this many days.
        #[arg(long, default_value_t = 3650)]
        days: u32,
    },
    /// Issue DIR/NAME.pem and DIR/NAME.key from the CA in DIR: with
    /// `--host`, the SBC's (a server's, for the addresses it is dialled
    /// at); without, a console's or a monitor's.
    Issue {
        /// The certificate's common name: what the gateway's
        /// `access.consoles` lists for a console.
        name: String,
        #[arg(long, default_value = "certs")]
        dir: PathBuf,
        /// A DNS name or IP address consoles dial the SBC at (repeatable).
        #[arg(long)]
        host: Vec<String>,
        #[arg(long, default_value_t = 825)]
        days: u32,
    },
}

pub fn run(command: &CertsCommand) -> Result<()> {
    match command {
        CertsCommand::Ca { dir, days } => make_ca(dir, *days),
        CertsCommand::Issue {
            name,
            dir,
            host,
            days,
        } => issue(dir, name, host, *days),
    }
}

fn validity(params: &mut CertificateParams, days: u32) -> Result<()> {
    if days == 0 {
        bail!("--days: expected at least 1");
    }
    let now = time::OffsetDateTime::now_utc();
    // A minute back: a peer whose clock is a little behind still accepts it.
    params.not_before = now - time::Duration::minutes(1);
    params.not_after = now + time::Duration::days(i64::from(days));
    Ok(())
}

pub(crate) fn make_ca(dir: &Path, days: u32) -> Result<()> {
    let (cert_path, key_path) = (dir.join("ca.pem"), dir.join("ca.key"));
    refuse_to_overwrite(&[&cert_path, &key_path])?;
    let key = KeyPair::generate().context("making the CA's key")?;
    let mut params = CertificateParams::new(Vec::<String>::new())?;
    params
        .distinguished_name
        .push(DnType::CommonName, "Capstan CA");
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut params, days)?;
    let cert = params.self_signed(&key).context("signing the CA")?;
    std::fs::create_dir_all(dir).with_context(|| format!("making {}", dir.display()))?;
    write(&cert_path, &cert.pem(), 0o644)?;
    write(&key_path, &key.serialize_pem(), 0o600)?;
    println!("made {} and {}", cert_path.display(), key_path.display());
    Ok(())
}

pub(crate) fn issue(dir: &Path, name: &str, hosts: &[String], days: u32) -> Result<()> {
    if name.is_empty()
        || !name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.')
    {
        bail!("certificate name {name:?}: expected letters, digits, '-', '_' or '.'");
    }
    let (ca_cert, ca_key) = (dir.join("ca.pem"), dir.join("ca.key"));
    let read = |p: &Path| {
        std::fs::read_to_string(p).with_context(|| {
            format!(
                "reading {} (make the CA first: capstan certs ca --dir {})",
                p.display(),
                dir.display()
            )
        })
    };
    let ca_key =
        KeyPair::from_pem(&read(&ca_key)?).context("the CA's key: not a PEM private key")?;
    let issuer = Issuer::from_ca_cert_pem(&read(&ca_cert)?, ca_key)
        .context("the CA's certificate: not a PEM certificate")?;
    let (cert_path, key_path) = (
        dir.join(format!("{name}.pem")),
        dir.join(format!("{name}.key")),
    );
    refuse_to_overwrite(&[&cert_path, &key_path])?;
    let mut params = CertificateParams::new(hosts.to_vec())
        .context("--host: expected DNS names or IP addresses")?;
    params.distinguished_name.push(DnType::CommonName, name);
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = if hosts.is_empty() {
        vec![ExtendedKeyUsagePurpose::ClientAuth]
    } else {
        vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ]
    };
    params.use_authority_key_identifier_extension = true;
    validity(&mut params, days)?;
    let key = KeyPair::generate().context("making the key")?;
    let cert = params
        .signed_by(&key, &issuer)
        .context("signing the certificate")?;
    write(&cert_path, &cert.pem(), 0o644)?;
    write(&key_path, &key.serialize_pem(), 0o600)?;
    let role = if hosts.is_empty() {
        "a console or monitor; list it in gateway.toml's access.consoles to let it command"
    } else {
        "a gateway's, dialled at the hosts given"
    };
    println!(
        "made {} and {} ({role})",
        cert_path.display(),
        key_path.display()
    );
    Ok(())
}

fn refuse_to_overwrite(paths: &[&Path]) -> Result<()> {
    if let Some(p) = paths.iter().find(|p| p.exists()) {
        bail!(
            "{} exists: not overwriting a certificate or key (remove it first)",
            p.display()
        );
    }
    Ok(())
}

fn write(path: &Path, text: &str, mode: u32) -> Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .with_context(|| format!("writing {}", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}
