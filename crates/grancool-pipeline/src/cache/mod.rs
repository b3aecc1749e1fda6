//! The cache and its keys: the typed stages, the members and the key of
//! every entry (`plan`), and the entries with their manifests, freshness
//! checks and locks (`store`), and one typed record per stage, what its
//! key is made of (`record`).

pub(crate) mod plan;
pub(crate) mod record;
pub(crate) mod store;
