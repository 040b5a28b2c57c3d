//! A lab's credentials directory (made by `deploy/make-certs.sh`) turned into Zenoh's mTLS and user-password keys.

use std::path::{Path, PathBuf};

/// The lab's certificate authority: the only issuer this process trusts.
pub const CA: &str = "ca.pem";
/// This host's certificate, signed by the lab's CA.
pub const CERT: &str = "cert.pem";
/// This host's private key.
pub const KEY: &str = "key.pem";
/// `USER:PASSWORD` lines: the first is what this process presents, all of them what it accepts.
pub const USRPWD: &str = "usrpwd";

#[derive(Debug, thiserror::Error)]
pub enum CredentialsError {
    #[error("credentials {dir}: none of ca.pem, cert.pem, key.pem or usrpwd is there")]
    Empty { dir: PathBuf },
    #[error("credentials {dir}: {missing} is missing (TLS needs ca.pem, cert.pem and key.pem)")]
    Incomplete { dir: PathBuf, missing: &'static str },
    #[error("credentials {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("credentials {path}: the first line must be USER:PASSWORD")]
    BadUsrpwd { path: PathBuf },
    #[error("endpoint {endpoint}: with TLS credentials every endpoint must be tls/HOST:PORT (a tcp/ one would let anyone in)")]
    PlainEndpoint { endpoint: String },
    #[error("zenoh configuration key {key}: {reason}")]
    Key { key: &'static str, reason: String },
}

/// What a credentials directory holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Credentials {
    /// The directory holds ca.pem, cert.pem and key.pem: mutual TLS.
    pub tls: Option<PathBuf>,
    /// The usrpwd file and its first line's user and password.
    pub usrpwd: Option<(PathBuf, String, String)>,
}

impl Credentials {
    /// Reads `dir`: mutual TLS if it holds the three PEM files, user-password if it holds `usrpwd`.
    pub fn load(dir: &Path) -> Result<Self, CredentialsError> {
        let has = |f: &str| dir.join(f).is_file();
        let pems = [CA, CERT, KEY];
        let tls = match pems.iter().filter(|f| has(f)).count() {
            0 => None,
            3 => Some(absolute(dir)?),
            _ => {
                let missing = pems.into_iter().find(|f| !has(f)).expect("one is missing");
                let dir = dir.to_path_buf();
                return Err(CredentialsError::Incomplete { dir, missing });
            }
        };
        let usrpwd = if has(USRPWD) {
            let path = absolute(dir)?.join(USRPWD);
            let text = std::fs::read_to_string(&path).map_err(|source| {
                let path = path.clone();
                CredentialsError::Read { path, source }
            })?;
            let first = text.lines().next().unwrap_or("");
            match first.split_once(':') {
                Some((u, p)) if !u.is_empty() && !p.is_empty() => {
                    Some((path, u.to_string(), p.to_string()))
                }
                _ => return Err(CredentialsError::BadUsrpwd { path }),
            }
        } else {
            None
        };
        if tls.is_none() && usrpwd.is_none() {
            let dir = dir.to_path_buf();
            return Err(CredentialsError::Empty { dir });
        }
        Ok(Self { tls, usrpwd })
    }

    /// Sets the Zenoh keys. With TLS, `endpoints` (this process's connect and listen endpoints)
    /// must all be `tls/` ones, and no other link protocol is accepted.
    pub fn apply(
        &self,
        c: &mut zenoh::Config,
        endpoints: &[String],
    ) -> Result<(), CredentialsError> {
        if let Some(dir) = &self.tls {
            if let Some(e) = endpoints.iter().find(|e| !e.starts_with("tls/")) {
                let endpoint = e.clone();
                return Err(CredentialsError::PlainEndpoint { endpoint });
            }
            let file = |f: &str| format!("{:?}", dir.join(f).display().to_string());
            set(c, "transport/link/protocols", r#"["tls"]"#)?;
            set(c, "transport/link/tls/root_ca_certificate", &file(CA))?;
            set(c, "transport/link/tls/listen_certificate", &file(CERT))?;
            set(c, "transport/link/tls/listen_private_key", &file(KEY))?;
            set(c, "transport/link/tls/connect_certificate", &file(CERT))?;
            set(c, "transport/link/tls/connect_private_key", &file(KEY))?;
            set(c, "transport/link/tls/enable_mtls", "true")?;
        }
        if let Some((path, user, password)) = &self.usrpwd {
            let quoted = |s: &str| format!("{s:?}");
            set(c, "transport/auth/usrpwd/user", &quoted(user))?;
            set(c, "transport/auth/usrpwd/password", &quoted(password))?;
            let dict = quoted(&path.display().to_string());
            set(c, "transport/auth/usrpwd/dictionary_file", &dict)?;
        }
        Ok(())
    }
}

fn set(c: &mut zenoh::Config, key: &'static str, json5: &str) -> Result<(), CredentialsError> {
    c.insert_json5(key, json5)
        .map_err(|e| CredentialsError::Key {
            key,
            reason: e.to_string(),
        })
}

fn absolute(dir: &Path) -> Result<PathBuf, CredentialsError> {
    std::path::absolute(dir).map_err(|source| CredentialsError::Read {
        path: dir.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir_with(files: &[(&str, &str)]) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        for (name, text) in files {
            std::fs::write(d.path().join(name), text).unwrap();
        }
        d
    }

    #[test]
    fn three_pem_files_mean_mutual_tls_on_tls_endpoints_only() {
        let d = dir_with(&[(CA, "x"), (CERT, "x"), (KEY, "x")]);
        let creds = Credentials::load(d.path()).unwrap();
        assert!(creds.tls.is_some() && creds.usrpwd.is_none());
        let mut c = zenoh::Config::default();
        creds.apply(&mut c, &["tls/10.0.0.1:7447".into()]).unwrap();
        assert_eq!(
            c.get_json("transport/link/tls/enable_mtls").unwrap(),
            "true"
        );
        assert_eq!(
            c.get_json("transport/link/protocols").unwrap(),
            r#"["tls"]"#
        );
        let err = creds.apply(&mut c, &["tcp/10.0.0.1:7447".into()]);
        assert!(
            matches!(err, Err(CredentialsError::PlainEndpoint { .. })),
            "{err:?}"
        );
    }

    #[test]
    fn a_missing_pem_file_is_named() {
        let d = dir_with(&[(CA, "x"), (KEY, "x")]);
        let err = Credentials::load(d.path()).unwrap_err();
        assert!(err.to_string().contains("cert.pem is missing"), "{err}");
        let empty = dir_with(&[]);
        assert!(matches!(
            Credentials::load(empty.path()),
            Err(CredentialsError::Empty { .. })
        ));
    }

    #[test]
    fn usrpwd_presents_its_first_line_and_accepts_the_file() {
        let d = dir_with(&[(USRPWD, "lab:s3cret\nother:pw\n")]);
        let creds = Credentials::load(d.path()).unwrap();
        let mut c = zenoh::Config::default();
        creds.apply(&mut c, &["tcp/10.0.0.1:7447".into()]).unwrap();
        assert_eq!(
            c.get_json("transport/auth/usrpwd/user").unwrap(),
            r#""lab""#
        );
        let bad = dir_with(&[(USRPWD, "no-colon\n")]);
        assert!(matches!(
            Credentials::load(bad.path()),
            Err(CredentialsError::BadUsrpwd { .. })
        ));
    }
}
