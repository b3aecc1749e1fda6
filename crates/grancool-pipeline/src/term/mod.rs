//! The terminal and the process: messages and stdout (`ui`), progress bars
//! (`progress`), SIGTERM, SIGUSR1 and SIGINT as one stop request (`stop`).

pub(crate) mod progress;
pub(crate) mod stop;
pub(crate) mod ui;
