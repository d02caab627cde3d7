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

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context as _, bail};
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
            out.push(Entry {
                salt,
                hash,
                principal: Principal {
                    name: name.into(),
                    sessions: Registry::quota(max),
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
pub async fn require(State(tokens): State<Arc<Tokens>>, mut req: Request, next: Next) -> Response {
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
