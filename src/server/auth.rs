//! Bearer tokens: `Authorization: Bearer TOKEN` on gRPC and on the HTTP API, checked against a
//! file of salted hashes (`auth.tokens_file`), one token a line:
//!
//! ```text
//! # NAME  MAX_SESSIONS  SALT_HEX  SHA256_HEX(salt ‖ token)
//! game-eu  500  9f3c…  41d2…
//! ```
//!
//! `recoil token new --name NAME --sessions N` makes a token and prints its line. Tokens are
//! random 256-bit strings, so one salted SHA-256 suffices (no password stretching); the hash is
//! compared in constant time; a token is never logged, only its name. `/healthz` and `/readyz`
//! stay open (probes). Each token may hold at most MAX_SESSIONS sessions at once (0 = no limit
//! of its own); past it, RESOURCE_EXHAUSTED. No tokens file: no authentication.
//!
//! The file is read again on SIGHUP and `POST /admin/reload` ([`TokenStore::reload`]): the new
//! set is swapped in atomically, so a token added works for the next request and a token
//! removed is refused from then on, while sessions already open go on. A token kept under the
//! same name and quota keeps its session count. A file that does not load changes nothing.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context as _, bail};
use arc_swap::ArcSwap;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq as _;

use super::limits::Registry;

/// Who a request came from: the token's name and its own session registry.
#[derive(Clone, Debug)]
pub struct Principal {
    pub name: Arc<str>,
    pub sessions: Arc<Registry>,
}

struct Entry {
    salt: Vec<u8>,
    hash: [u8; 32],
    principal: Principal,
}

/// The tokens accepted.
pub struct Tokens(Vec<Entry>);

impl Tokens {
    /// Reads a tokens file; a bad line is an error with its line number.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        Self::load_after(path, None)
    }

    /// Tokens named in the file.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Reads a tokens file; a token that `previous` holds under the same name and quota keeps
    /// its session registry (so its open sessions still count against its quota).
    fn load_after(path: &Path, previous: Option<&Tokens>) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("auth.tokens_file {}", path.display()))?;
        let mut out = Vec::new();
        let mut names = HashMap::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let at = || format!("{}:{}", path.display(), i + 1);
            let f: Vec<&str> = line.split_whitespace().collect();
            let [name, quota, salt, hash] = f[..] else {
                bail!("{}: want NAME MAX_SESSIONS SALT_HEX SHA256_HEX", at());
            };
            let quota: usize = quota
                .parse()
                .with_context(|| format!("{}: MAX_SESSIONS {quota:?}", at()))?;
            let salt = hex::decode(salt).with_context(|| format!("{}: SALT_HEX", at()))?;
            let hash: [u8; 32] = hex::decode(hash)
                .ok()
                .and_then(|h| h.try_into().ok())
                .with_context(|| format!("{}: SHA256_HEX is not 64 hex digits", at()))?;
            if names.insert(name.to_string(), ()).is_some() {
                bail!("{}: the name {name:?} is used twice", at());
            }
            let max = if quota == 0 { usize::MAX } else { quota };
            let sessions = previous
                .and_then(|p| p.0.iter().find(|e| &*e.principal.name == name))
                .map(|e| e.principal.sessions.clone())
                .filter(|r| r.max() == max)
                .unwrap_or_else(|| Registry::quota(max));
            out.push(Entry {
                salt,
                hash,
                principal: Principal {
                    name: name.into(),
                    sessions,
                },
            });
        }
        Ok(Self(out))
    }

    /// The principal of `token`, if it is one of ours.
    pub fn check(&self, token: &str) -> Option<&Principal> {
        let mut found = None;
        // Every entry is compared, so the time does not tell which one matched.
        for e in &self.0 {
            let h = digest(&e.salt, token);
            if bool::from(h.ct_eq(&e.hash)) {
                found = Some(&e.principal);
            }
        }
        found
    }
}

/// The tokens accepted now, and the file they are read from again on reload.
pub struct TokenStore {
    path: PathBuf,
    current: ArcSwap<Tokens>,
}

impl TokenStore {
    /// Reads `path`; an error names the file and the bad line.
    pub fn open(path: &Path) -> anyhow::Result<Arc<Self>> {
        Ok(Arc::new(Self {
            path: path.to_path_buf(),
            current: ArcSwap::from_pointee(Tokens::load(path)?),
        }))
    }

    /// The tokens accepted now.
    pub fn current(&self) -> Arc<Tokens> {
        self.current.load_full()
    }

    /// Reads the file again and swaps the new tokens in; the number of tokens now accepted.
    /// On error the tokens before stay and the error says why.
    pub fn reload(&self) -> anyhow::Result<usize> {
        let old = self.current();
        let new = Tokens::load_after(&self.path, Some(&old))
            .context("tokens file refused; the tokens loaded before stay")?;
        let n = new.len();
        self.current.store(Arc::new(new));
        tracing::info!(file = %self.path.display(), tokens = n, "tokens reloaded");
        Ok(n)
    }
}

fn digest(salt: &[u8], token: &str) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(salt);
    h.update(token.as_bytes());
    h.finalize().into()
}

/// A new random token and its tokens-file line.
pub fn new_token(name: &str, max_sessions: usize) -> (String, String) {
    let token = hex::encode(rand::random::<[u8; 32]>());
    let salt = rand::random::<[u8; 16]>();
    let line = format!(
        "{name} {max_sessions} {} {}",
        hex::encode(salt),
        hex::encode(digest(&salt, &token))
    );
    (token, line)
}

/// Paths that need no token: the probes, and the viewer's static files (the page and its
/// scripts hold no data; the page asks for a token before it reads any).
fn open_path(path: &str) -> bool {
    matches!(
        path,
        "/healthz" | "/readyz" | "/" | "/viewer" | "/favicon.ico"
    ) || path.starts_with("/web/")
}

/// The middleware: lets open paths through, else wants a valid bearer token (the WebSocket
/// may also pass it as `?access_token=`, since browsers cannot set the header there) and
/// attaches its [`Principal`] to the request.
pub async fn require(
    State(store): State<Arc<TokenStore>>,
    mut req: Request,
    next: Next,
) -> Response {
    if open_path(req.uri().path()) {
        return next.run(req).await;
    }
    let grpc = req
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/grpc"));
    let header_token = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    let query_token = req
        .uri()
        .query()
        .and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("access_token=")));
    let tokens = store.current.load();
    let (reason, principal) = match header_token.or(query_token) {
        None => ("missing bearer token", None),
        Some(t) => match tokens.check(t) {
            Some(p) => ("", Some(p.clone())),
            None => ("invalid bearer token", None),
        },
    };
    match principal {
        Some(p) => {
            tracing::trace!(token = %p.name, "authenticated");
            req.extensions_mut().insert(p);
            next.run(req).await
        }
        None if grpc => tonic::Status::unauthenticated(reason).into_http(),
        None => {
            let mut r = (StatusCode::UNAUTHORIZED, format!("{reason}\n")).into_response();
            r.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            r
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_check_and_bad_lines_say_where() {
        let dir = tempfile::tempdir().unwrap();
        let (t1, l1) = new_token("a", 2);
        let (t2, l2) = new_token("b", 0);
        let f = dir.path().join("tokens");
        std::fs::write(&f, format!("# comment\n{l1}\n\n{l2}\n")).unwrap();
        let tokens = Tokens::load(&f).unwrap();
        assert_eq!(tokens.check(&t1).unwrap().name.as_ref(), "a");
        assert_eq!(tokens.check(&t2).unwrap().name.as_ref(), "b");
        assert!(tokens.check("nope").is_none());
        assert!(tokens.check(&t1[..10]).is_none());
        std::fs::write(&f, format!("{l1}\nb 1 zz 00\n")).unwrap();
        let e = Tokens::load(&f).err().unwrap().to_string();
        assert!(e.ends_with(":2: SALT_HEX"), "{e}");
        std::fs::write(&f, format!("{l1}\n{l1}\n")).unwrap();
        let e = format!("{:#}", Tokens::load(&f).err().unwrap());
        assert!(e.contains(":2: the name \"a\" is used twice"), "{e}");
    }
}
