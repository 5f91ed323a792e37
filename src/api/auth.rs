//! Bearer-token authentication as an extractor: a handler (or the router's layer) that
//! takes [`Authorized`] only runs for a request with a valid `Authorization` header.

use axum::extract::FromRequestParts;
use axum::http::header::AUTHORIZATION;
use axum::http::request::Parts;
use sha2::{Digest, Sha256};

use super::{ApiError, AppState};

/// Proof that the request carried a valid token.
#[derive(Debug, Clone, Copy)]
pub struct Authorized;

impl FromRequestParts<AppState> for Authorized {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let header = parts
            .headers
            .get(AUTHORIZATION)
            .ok_or_else(|| ApiError::unauthorized("missing header Authorization: Bearer <token>"))?;
        let text =
            header.to_str().map_err(|_| ApiError::unauthorized("Authorization header is not ASCII"))?;
        let token = bearer_token(text)
            .ok_or_else(|| ApiError::unauthorized("Authorization must be `Bearer <token>`"))?;
        if state.token_valid(token) {
            Ok(Authorized)
        } else {
            Err(ApiError::unauthorized("invalid token"))
        }
    }
}

/// The token of `Bearer <token>`. The scheme's name is case-insensitive (RFC 9110
/// section 11.1) and one or more spaces follow it.
fn bearer_token(header: &str) -> Option<&str> {
    let (scheme, rest) = header.split_once(' ')?;
    if !scheme.eq_ignore_ascii_case("bearer") {
        return None;
    }
    let token = rest.trim_start_matches(' ').trim_end();
    (!token.is_empty()).then_some(token)
}

/// Tokens are compared as SHA-256 digests in constant time, so neither the length nor
/// a prefix of a valid token leaks through timing.
#[derive(Debug, Clone)]
pub struct Tokens {
    digests: Vec<[u8; 32]>,
}

impl Tokens {
    pub fn new(tokens: &[String]) -> Self {
        Self { digests: tokens.iter().map(|t| digest(t)).collect() }
    }

    pub fn is_empty(&self) -> bool {
        self.digests.is_empty()
    }

    pub fn valid(&self, token: &str) -> bool {
        let d = digest(token);
        let mut any = false;
        for known in &self.digests {
            let diff = known.iter().zip(d.iter()).fold(0u8, |acc, (a, b)| acc | (a ^ b));
            any |= diff == 0;
        }
        any
    }
}

fn digest(t: &str) -> [u8; 32] {
    Sha256::digest(t.as_bytes()).into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens() {
        let t = Tokens::new(&["a-long-enough-token".into(), "another-token-0123".into()]);
        assert!(t.valid("another-token-0123"));
        assert!(!t.valid("another-token-012"));
        assert!(!t.valid(""));
        assert!(!Tokens::new(&[]).valid(""));
    }

    #[test]
    fn the_scheme_is_case_insensitive() {
        for h in ["Bearer abc", "bearer abc", "BEARER abc", "bEaReR   abc", "Bearer abc "] {
            assert_eq!(bearer_token(h), Some("abc"), "{h:?}");
        }
        for h in ["Bearerabc", "Basic abc", "Bearer", "Bearer ", "Bearers abc", " Bearer abc"] {
            assert_eq!(bearer_token(h), None, "{h:?}");
        }
    }
}
