//! # grancool-md
//!
//! Second stage of the pipeline (init → **md** → coarse → correlate → scale):
//! the molecular-dynamics engine of physics §1-3, as pure data in, data out. It
//! reads and writes no files; the CLI's `md` stage feeds it a snapshot and
//! stores what the [`Observer`] hands out (snapshots, thermo rows,
//! checkpoints).
//!
//! ## Integration scheme
//! Velocity Verlet for the conservative shell force, with the solid friction
//! as a separate impulse sub-step at fixed positions (operator splitting):
//!
//! ```text
//! v += F_n dt / 2m;  x += v dt;  F_n = F_n(x);  v += F_n dt / 2m;  friction(dt)   (Scheme::Split)
//! v += F_n dt / 2m;  x += v dt;  F_n = F_n(x);  friction(dt);  v += F_n dt / 2m   (Scheme::HalfStep)
//! ```
//!
//! `Split` takes the friction direction from the velocity after the full
//! conservative step (a predictor of v(t + dt)); `HalfStep` from the
//! half-step velocity v(t + dt/2). The tests show the measured observables
//! (T(t), W_friction, contacts) agree between them and with dt / 2.
//!
//! In a step longer than the base step (the adaptive rule's), two
//! corrections (the engine's module `turn`, in both engines alike) make a
//! binary collision second order across its three non-smooth points, so
//! that the rule can take longer steps. A step of dt is the paper's plain
//! velocity Verlet (errors at dt = 0.0005 up to 1e-3, first order in the
//! friction), with the rule or without, at the cost it had (the kinks' two
//! passes over the contacts took 20 % of a hot gas's step at N = 400000).
//! - **kinks**: V'' jumps at r2, so the force grows as k_s (r2 − r) from a
//!   contact's edge (k_s = 2 V0 / (r2 − r1)²). A pair that crossed r2 in a
//!   step's drift (found from the straight flight of the drift, at its
//!   start and end) gets the impulse ½ K (s − dt/2)² that the kicks at the
//!   steps' points miss of that ramp, with its friction: K is k_s times the
//!   normal speed at the crossing, s the time between the crossing and the
//!   point inside. Entering and leaving alike, in both schemes.
//! - **turn** (`Split`): for a contact that is both particles' only one, the
//!   step whose impulse reverses the normal relative velocity integrates
//!   that impulse's kick-and-friction flow in 16 sub-steps instead of
//!   giving all of its friction one direction.
//!
//! Measured 2026-12-18 on two-body collisions (μ = 0.1, 16 speeds 0.02-3,
//! tests/collisions.rs): at the longest steps the rule allows with n_c = 12
//! (7 base steps for cold speeds), the worst error of the outgoing relative
//! velocity is 1.3e-3 head on and 1.7e-3 oblique, against 2.6e-3 and 3.6e-3
//! without the corrections. Elastic, head on: 5e-5 against 3.0e-3. With
//! the corrections at dt = 0.0005 the head-on error would be 4e-6 to 3e-5
//! (1e-3 without). μ = 0.15 gives
//! 2.1e-3 and μ = 0.3 4.7e-3 at n_c = 12: larger frictions want a larger
//! n_c.
//!
//! The friction sub-step gives every pair (i, j) inside the shell the impulse
//! J = min(μ |F_n| dt, m |v_rel| / (n_i + n_j)) along v_rel = v_i − v_j (onto j,
//! the opposite onto i), all pairs at once from the same velocities, where
//! n_i counts the shell contacts of i. The cap is the stick limit (a pair's
//! own impulse at most stops its relative velocity, never reverses it), and
//! with n_i + n_j in place of 2 it also guarantees that the simultaneous
//! impulses of a particle's several contacts never add energy (Cauchy-Schwarz
//! on Σ |Δv|²). The kinetic energy each sub-step removes is accumulated
//! exactly into `W_friction`, so E_kin + E_pot + W_friction − E_0 measures the
//! Verlet error alone.
//!
//! ## Time step
//! The paper's protocol is a fixed dt = 0.0005 ([`Protocol::dt`]). With
//! [`Protocol::dt_max`] set, an adaptive rule ([`timestep`]) lengthens the
//! step as the gas cools, in whole multiples of dt (so every output time is
//! still exact): dt_allowed = π / (n_c ω), ω the frequency of the relative
//! motion at the turning point of the stiffest collision the next step can
//! meet (every current contact, and a head-on meeting of two particles at
//! the fastest speed). Velocity Verlet is self-starting, so the kick, the
//! drift, the friction impulse μ |F_n| dt and its stick cap all use the
//! current step; friction work stays exact. [`Engine::step`] counts base
//! steps of dt, [`Engine::n_steps`] the integration steps taken. The
//! default n_c = 12 keeps the two-body errors above under 2e-3 at μ = 0.1
//! (it was 24 before the kinks and the turn, for the same bound).
//!
//! ## Neighbours
//! A cell list (cells of side ≥ r2 + skin) feeds a half Verlet list (each
//! pair once, from its lower index) rebuilt when some particle has moved more
//! than skin / 2 since the last build. The exact displacement check runs only
//! when a running bound (the fastest speed times dt, summed) passes skin / 2.
//! At every build the particles are re-sorted by cell, so that neighbours in
//! space are neighbours in memory, and each particle's list entries are
//! sorted by their build distance (the order of the contacts).
//!
//! Pairs sleep between checks. A second running bound, the *sweep* (the
//! same sum of fastest speed times dt since the build, never reset to the
//! exact displacement), bounds how far any particle can have moved between
//! two of its values. A pair measured at distance r when the sweep was s
//! cannot come inside r2 before the sweep reaches its *wake*
//! s + (r − r2)/2 (rounded down): the force pass measures only the pairs
//! whose wake has come, and those that turn out apart get a new wake.
//! Contacts are checked every step. At the build the wake is (d0 − r2)/2, so
//! just after a build only pairs within r2 are checked. At T = 1 about 16-19 %
//! of the list is measured per step (it was 62 % with a filter on the build
//! distance alone), and the result is the same set of contacts in the same
//! order. Cold, slow gases check fewer pairs still and rebuild rarely.
//!
//! ## Passes of a step
//! Particles are split into fixed chunks. 1. kick + drift (per particle).
//! 2. Contact search over the chunk's due pairs (distance, normal, |F_n|),
//! each contact stored once, in the chunk of its lower index; contacts whose
//! upper index lies in another chunk are indexed for that chunk. 3. Gather:
//! each chunk sums the forces and counts the contacts of its own particles
//! from its contacts and those reaching in, in a fixed order, and kicks the
//! contacted ones. 4. Friction impulses per contact. 5. Gather of the
//! impulses. No pass scatters into another chunk's particles, so the passes
//! run in parallel without atomics; a pair's force and impulse are computed
//! once and enter its two particles with opposite signs, so Newton's third
//! law holds exactly. Only contacted particles are kicked and get friction,
//! so those passes cost less as the gas cools.
//!
//! ## Engines
//! Two integrators drive the same physics ([`EngineMode`], `grancool md
//! --engine`, `protocol.engine`):
//! - **stepped** (the reference): every step drifts every particle and
//!   scans the list for contacts, as above. Its cost is N per step.
//! - **event**: for the dilute late stage, where after t = 100 more than
//!   99 % of the particles touch nobody between two steps. A free particle
//!   is not visited: its position is kept at a *stamp* step and is
//!   x_stamp + v (s − stamp) dt at step s, written out only when a contact
//!   begins, at a list build, or in a copy for a snapshot or checkpoint.
//!   For every list pair of two free particles the first step at which
//!   their straight flights come within r2 + 10⁻⁸ is predicted (a
//!   quadratic, with the pair's image fixed at the prediction) and kept in
//!   a binary heap; a contact begins on the first step of the grid at or
//!   after it, as in the stepped engine. A step visits the particles in
//!   contact (velocity Verlet and the friction sub-step exactly as above),
//!   their list neighbours whose wake has come (the same sweep bound as
//!   the stepped engine's sleeping pairs), and the predictions that have
//!   come due; a prediction made before one of its particles' velocities
//!   changed is stale and dropped (a per-particle epoch), and a particle
//!   that leaves contact predicts its pairs again. The fastest speed (for
//!   the list's displacement bound and the step rule) is exact: a heap of
//!   the free particles' speeds with the active ones scanned, so both
//!   engines take the same strides. The list is rebuilt at the first step
//!   whose exact largest displacement passes skin / 2, as before; the exact
//!   O(N) check runs only when a bound says it may (free particles by their
//!   own speeds, the contacted ones by the sweep), about once per build.
//!   A contacted particle scans its neighbours only when the least of their
//!   wakes has come (the last step's contacts are measured from the contact
//!   list). Each particle's flight, force, friction change, counts and flags
//!   share two cache lines (`Hot`): the particles in contact are scattered,
//!   and one array per quantity cost a cache miss per array and visit.
//!   A particle's velocity goes into the packed arrays when it leaves a
//!   contact, so a thermo row's pass over all N velocities reads those (24
//!   bytes a particle) and the flights of the particles in contact (marked,
//!   one bit each), not every flight's cache lines.
//!   Its cost is the contacts and the events per step, plus the list
//!   builds (about 200 ms each at N = 400000); its steps run serially, so
//!   in the late stage two members at once (`--jobs 2`) use two cores
//!   better than one member (docs/benchmarks.md).
//! - **auto** (the CLI's and the pipeline's default): starts stepped and
//!   decides at each list build from the contacts of the last step: below
//!   1 % of N it enters the event engine, above 3 % it goes back. The
//!   thermo rows count the event engine's steps (`event_steps`) and
//!   `grancool md` says how many steps each engine took.
//!
//! Both engines find the same contacts at every step: the predictions are
//! early, never late (a pair measured before it touches is predicted again),
//! so the schedule decides only what is measured, not what is found; a
//! test compares the event engine's contacts with an all-pairs scan at
//! every step. The two engines' trajectories differ only by the rounding of
//! x_stamp + v t against the stepped sums of v dt (1e-9 after 600 steps in
//! the tests, which then diverge as any two MD runs do: the ensemble
//! comparison is in the README's engine section). A checkpoint of the
//! event engine carries the stamps and the stamped positions, so a restore
//! continues bit-identically with a heap built afresh.
//!
//! ## Exact collisions
//! With `collisions: exact` ([`Collisions`], `grancool md --collisions`),
//! the event engine solves a contact whole at its start when it can: a new
//! contact of two free particles in no other contact of the step, that no
//! third particle can reach before the engine next looks at the pair after
//! its end. The contact's start is the exact crossing of r2 on the two
//! straight flights (not the step it was found at); the relative motion
//! through the shell, normal force and Coulomb friction, is integrated in
//! the pair's plane by Gragg-Bulirsch-Stoer extrapolation to about 1e-11 a
//! step (module [`exact`]); both particles then fly from the contact's end
//! with the outgoing velocities (momentum exact: the centre of mass flies
//! straight). Such a pair is *held*: nothing measures it until the first
//! step at or after its end. Reachability is bounded conservatively (each
//! particle stays within (u_max / 2)(t − t_c) of a point flying with the
//! centre of mass; a neighbour in a stepped contact strays at most
//! (v_cap + |v_k|) T from its straight flight, v_cap twice the fastest
//! speed at the start, which every step checks while holds last; a free
//! neighbour flies straight until the engine finds it in a contact, and
//! then the hold is checked again with it as one in a stepped contact and
//! ended on its path if it fails: md 0.5.3; a held neighbour counts by its
//! own hold's end and speed bound, and that hold is checked again with the
//! new pair held, in turn until no check ends a hold: md 0.5.4, where 0.5.3
//! refused a hold beside a held pair, 46 % of its stepped contacts late). Everything else is stepped as
//! before, and counted: `grancool md -v` reports the contacts solved whole,
//! the stepped ones, those the solve refused (μ ≥ 1), the holds ended on
//! their path (by a list build, the speed bound or a recheck: the pair's
//! path state becomes a stepped contact), those a recheck ended, those
//! the speed bound ended, and the holds held again from inside the shell
//! at a list build: since md 0.5.4 the holds a build ends (it renumbers the
//! particles) are held again in that step from their solved state, where
//! still in no other contact and isolated, so a build no longer turns the
//! rest of ~900 contacts (N = 400000, late) into stepped ones; the solve
//! then starts inside the shell, its speed bound counting the shell's
//! energy there.
//! Thermo rows, snapshots and checkpoints read a held pair on its path at
//! their time (from the solve's stored steps, one short step each), so T,
//! E_pot and W_friction are those of that time; a checkpoint keeps each
//! hold's record (the flights before the contact, or the state where it was
//! held from inside, and the step it was found), so a restore solves it
//! again bit for bit. Measured
//! (tests/exact_engine.rs): 27 two-body collisions through the engine
//! (relative speed 0.02-3, impact parameter 0-0.9 r2, μ = 0.1-0.3) within
//! 1e-10 of an independent RK4 and of the head-on closed form
//! |u_out| = |u_in| ((1 − μ)/(1 + μ))^½. The solve costs about 480
//! right-hand sides (about 8 µs a late contact; its five midpoint
//! sequences run side by side, which the processor overlaps): on a cooled
//! gas the exact mode is slower than the stepped contacts today
//! (docs/benchmarks.md); it is opt-in, and `stepped` stays the default and
//! the md 0.5 cache keys.
//!
//! ## Thermo rows late (md 0.5.2)
//! While the event engine runs, a thermo row's velocity moments (E_kin, the
//! momentum, the kurtosis) come from running sums of Σ v_k, Σ v_k², Σ v_k⁴
//! kept exactly in fixed point (engine module `moments`): updated when a
//! particle's velocity leaves a contact, recounted at list builds, plus the
//! particles in contact now (a scan of one bit a particle) and the held
//! pairs on their paths. So a row reads O(contacts) velocities, not N: on a
//! cold gas (T = 10⁻⁴) a row took 683 µs against the full pass's 9137 µs at
//! N = 400000 (13.4x), 21.9x at 50000 (`cargo bench --bench md -- --thermo`,
//! docs/benchmarks.md, 2026-12-24, one thread). Exact sums do not drift
//! and do not depend on the order of updates: they equal a recount bit for
//! bit (checked at every checkpoint, [`MdError::SumsDrifted`] if not), and
//! a restored run's rows are the uninterrupted run's (tests/exact_engine.rs).
//! Against md 0.5.1's f64 pass the rows differ in the last bits only; the
//! trajectories are the same.
//!
//! ## Without a global step ([`Edmd`])
//! A third engine, not yet one of md's (`grancool edmd` runs it from a
//! snapshot): every particle flies at its own time, events (touches, cell
//! crossings, contact ends, interrupts, cluster ticks) come from one queue,
//! an isolated contact is one event solved by [`exact::contact_path`], and
//! a contact a third body can reach (a rigorous bound on how far each
//! particle strays from its entry position carried with the centre of mass:
//! the deepest reach its energy allows and the angle the pair turns) is
//! stepped in a cluster by the scheme above on a grid of ticks. Its module
//! docs (engine/edmd.rs) say how; docs/benchmarks.md what it costs. Its
//! state ([`EdmdState`]) continues bit-identically from anywhere, inside
//! contacts and clusters too (the queue predicted again from it; a test
//! restores five times along a run). It has no thermo rows, checkpoint
//! files or relaxation yet, and is not faster than the event engine.
//!
//! ## How the hot loops are written
//! The crate forbids `unsafe`, so there are no intrinsics: the loops are
//! shaped so that the compiler keeps them in registers or vectorises them
//! with the baseline x86-64 instructions (SSE2), and each shape keeps the
//! floating-point results of the plain loop bit for bit (unit-tested).
//! - The list build reads each cell's 27 neighbours as up to 18 runs of
//!   consecutive particles (a row's three cells along z are adjacent in
//!   memory), each with the image shift that replaces the minimum image:
//!   with at least 5 cells a side the shift is what `min_image` would
//!   subtract, so d² is the same value.
//! - The contact search measures its due pairs in blocks of 256, in three
//!   passes: the separations, then the square roots and wakes as vector
//!   loops, then the branch-free compaction into contacts, which thus no
//!   longer waits on a square root per pair.
//! - The drift moves a coordinate array in groups of 8 and wraps a group
//!   only if one of its values leaves (0, l) (a vector min and max decide);
//!   the largest v² is kept in 4 lanes.
//! - The force gather sets a bit per touched particle and counts the
//!   contacts per particle only when there is friction (the stick limit is
//!   the counts' one reader).
//!
//! ## Determinism
//! The chunk size is a function of N alone (never of the thread count); each
//! particle's sums run over the records in a fixed order, and global sums
//! are taken chunk by chunk in a fixed order. Trajectories and thermo are
//! bit-identical for any `RAYON_NUM_THREADS`, and a state restored with its
//! reference positions and displacement bound ([`EngineState`]) continues
//! bit-identically.
//!
//! ## Threads
//! A step runs five short parallel passes. Drive the engine from inside a
//! rayon pool (`ThreadPool::install`), as the CLI does: called from outside,
//! every pass pays a wake-up of the caller, measured at 20 % of the step time
//! at N = 50000. [`run`] also keeps the pool's other workers polling for
//! the next pass instead of sleeping ([`with_warm_pool`]): on two threads
//! that took a cooled gas of N = 50000 from 13076 context switches in 5000
//! steps to 261, and from 111 to 176 M particle-steps/s (2026-12-16).

/// This crate's version: part of the cache key of what its stage computes.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

mod engine;
pub mod exact;
mod protocol;
pub mod timestep;
mod warm;

pub use engine::{
    CollisionCounts, Collisions, Contact, DEFAULT_SKIN, Edmd, EdmdCounts, EdmdEnergy, EdmdError,
    EdmdPair, EdmdState, Engine, EngineMode, EngineState, Flight, HeldRecord, MdError, MdParams,
    Scheme, StateError, StepCost, Timings, VelocityMoments,
};
pub use protocol::{
    DEFAULT_STEPS_PER_CONTACT, MAX_STEPS, MIN_CHECKPOINT_SECS, Observer, OutputError, Protocol,
    RunError, ThermoRow, run,
};
pub use timestep::DtRule;
pub use warm::with_warm_pool;

/// The cooling's friction coefficient when none is given (`grancool md`).
pub const DEFAULT_MU: f64 = 0.1;
