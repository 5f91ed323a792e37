//! The one way a workflow error carries the catalog's own: every workflow error enum has a
//! `Catalog(CatalogError)` variant, and [`CatalogCause`] takes it back out at the edges (CLI
//! exit codes 3/4, the API's 404/409). The impls come from one macro, [`catalog_cause!`], so
//! a new workflow error gets it by being named there, not by writing the match again.

use crate::catalog::CatalogError;

/// A workflow error that may be the catalog's own: the edges take it back with
/// [`CatalogCause::into_catalog`] to tell what it was.
pub trait CatalogCause: Sized {
    /// The catalog error this is, or `self` when it is another one.
    fn into_catalog(self) -> Result<CatalogError, Self>;
}

/// [`CatalogCause`] for error enums whose variant `Catalog(CatalogError)` is the catalog's
/// error (any other variant is not, so a workflow wrapping another workflow's error lifts its
/// catalog error into its own `Catalog` when converting).
macro_rules! catalog_cause {
    ($($error:ty),+ $(,)?) => {
        $(
            impl $crate::workflows::CatalogCause for $error {
                fn into_catalog(self) -> Result<$crate::catalog::CatalogError, Self> {
                    match self {
                        Self::Catalog(e) => Ok(e),
                        e => Err(e),
                    }
                }
            }
        )+
    };
}

pub(crate) use catalog_cause;
