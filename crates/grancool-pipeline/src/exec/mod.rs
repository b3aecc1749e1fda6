//! The executors: who computes the members' chains (`executor`: the trait
//! and the local one; `slurm`), how each stage computes its entry from
//! its typed record (`stage`), one pass over the plan (`run`), and what a
//! run would do, as `status`, `dag` and `gc` say it (`inspect`).

pub(crate) mod estimate;
pub(crate) mod executor;
pub(crate) mod inspect;
pub(crate) mod run;
pub(crate) mod slurm;
pub(crate) mod stage;
