//! How the commands turn a workflow's error into the process's: shared by every command
//! module, so none of them imports back from the router that calls it.

use crate::workflows::CatalogCause;

/// A workflow's error at the edge: a catalog error passed on as itself, so that
/// `exit_code` still tells not found (3) and conflict (4) from the rest.
pub(crate) fn workflow_error<E>(e: E) -> anyhow::Error
where
    E: CatalogCause + std::error::Error + Send + Sync + 'static,
{
    match e.into_catalog() {
        Ok(c) => c.into(),
        Err(e) => e.into(),
    }
}
