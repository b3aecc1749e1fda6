//! The results: the folder a run publishes, swapped in whole (`publish`),
//! the report page over it (`page`), and two pipelines' ensembles side by
//! side (`compare`).

pub(crate) mod compare;
pub(crate) mod page;
pub(crate) mod publish;
pub(crate) mod study;
