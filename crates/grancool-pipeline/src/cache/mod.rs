//! The cache and its keys: the typed stages, the members and the key of
//! every entry (`plan`), and the entries with their manifests, freshness
//! checks and locks (`store`).

pub(crate) mod plan;
pub(crate) mod store;
