//! Recognition over archived sessions: reads a session's file (`archive`), runs a stored model
//! (`recognition`) and returns serialisable summaries. Shared by the `recognize` commands and
//! the `posture` / `trajectory` job kinds.

pub mod posture;
pub mod trajectory;
