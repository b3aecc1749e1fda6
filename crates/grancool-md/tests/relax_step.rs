//! The elastic relaxation at its own step (`Protocol::dt_relax`): its
//! stride, where it ends, its energy, and a resume inside it.

mod common;

use common::{bits, dense};
use grancool_core::Model;
use grancool_md::{Engine, EngineState, MdParams, Observer, OutputError, Protocol, ThermoRow};

/// Records the thermo rows; keeps the state at one step if asked.
#[derive(Default)]
struct Record {
    rows: Vec<ThermoRow>,
    keep_at: Option<u64>,
    kept: Option<EngineState>,
    stop: bool,
}

impl Observer for Record {
    fn thermo(&mut self, row: &ThermoRow) -> Result<(), OutputError> {
        self.rows.push(*row);
        Ok(())
    }
    fn snapshot(&mut self, _: &Engine, _: usize, _: f64) -> Result<(), OutputError> {
        Ok(())
    }
    fn checkpoint_due(&mut self, step: u64) -> bool {
        self.keep_at == Some(step)
    }
    fn checkpoint(&mut self, engine: &Engine) -> Result<(), OutputError> {
        self.kept = Some(engine.state());
        self.stop = true;
        Ok(())
    }
    fn stop_requested(&mut self) -> bool {
        self.stop
    }
}

fn proto(dt_relax: Option<f64>) -> Protocol {
    Protocol {
        t_relax: 2.0,
        t_end: 0.5,
        dt_relax,
        thermo_every: 100,
        snapshots_per_decade: 0,
        ..Protocol::default()
    }
}

fn params(p: &Protocol) -> MdParams {
    p.md_params(Model {
        mu: 0.1,
        ..Model::default()
    })
    .unwrap()
}

#[test]
fn dt_relax_is_a_whole_multiple_of_dt_or_refused_by_name() {
    assert_eq!(proto(None).relax_stride().unwrap(), None);
    assert_eq!(proto(Some(0.0005)).relax_stride().unwrap(), Some(1));
    assert_eq!(proto(Some(0.002)).relax_stride().unwrap(), Some(4));
    for bad in [0.00125, 0.0045, 0.0, -0.001, f64::NAN, f64::INFINITY] {
        let p = proto(Some(bad));
        let e = p.validate().unwrap_err();
        assert_eq!(e.field, "dt_relax", "{bad}: {e}");
        assert!(e.to_string().contains("whole multiple"), "{bad}: {e}");
    }
}

#[test]
fn the_relaxation_strides_lands_on_t0_and_conserves_energy() {
    let (p0, b) = dense(3000, 1.1, 7);
    let run = |dt_relax| {
        let pr = proto(dt_relax);
        let mut e = Engine::new(p0.clone(), b, params(&pr)).unwrap();
        let mut obs = Record::default();
        grancool_md::run(&mut e, &pr, &mut obs).unwrap();
        (obs.rows, e.n_steps())
    };
    let (plain, n_plain) = run(None);
    let (wide, n_wide) = run(Some(0.002));
    let n_relax = proto(None).n_relax();
    let n_cool = (0.5f64 / 0.0005).round() as u64;
    // Every step of the relaxation 4 base steps long, the cooling's 1.
    assert_eq!(n_plain, n_relax + n_cool);
    assert_eq!(n_wide, n_relax / 4 + n_cool);
    // The same thermo times; a row at t = 0, the relaxation's end.
    let t = |r: &[ThermoRow]| r.iter().map(|r| r.step).collect::<Vec<_>>();
    assert_eq!(t(&plain), t(&wide));
    let at0 = wide
        .iter()
        .find(|r| r.step == n_relax)
        .expect("a row at t = 0");
    assert_eq!(at0.t, 0.0);
    assert_eq!(at0.w_friction, 0.0, "no friction in the relaxation");
    // The rows of the relaxation say its step; the cooling's, dt.
    assert!(
        wide.iter()
            .filter(|r| r.step > 0 && r.step < n_relax)
            .all(|r| r.dt == 0.002)
    );
    assert_eq!(wide.last().unwrap().dt, 0.0005);
    // Elastic: kinetic + shell energy conserved to the step's accuracy
    // (velocity Verlet's error grows as dt²: 2.3e-5 E0 at dt, 3.7e-4 at
    // 4 dt here, 2026-12-24).
    let worst = |r: &[ThermoRow]| {
        r.iter()
            .filter(|r| r.step <= n_relax)
            .map(|r| r.residual.abs())
            .fold(0.0, f64::max)
    };
    let e0 = plain[0].e_kin + plain[0].e_pot;
    assert!(worst(&plain) < 1e-4 * e0, "plain {} of {e0}", worst(&plain));
    assert!(
        worst(&wide) < 1e-3 * e0 && worst(&wide) > worst(&plain),
        "dt_relax {} against dt {} of {e0}",
        worst(&wide),
        worst(&plain)
    );
    // And a different trajectory: the stride acts.
    assert_ne!(
        at0.e_kin,
        plain.iter().find(|r| r.step == n_relax).unwrap().e_kin
    );
}

#[test]
fn a_resume_inside_the_relaxation_continues_bit_identically() {
    let (p0, b) = dense(3000, 1.1, 8);
    let pr = proto(Some(0.002));
    let mut straight = Engine::new(p0.clone(), b, params(&pr)).unwrap();
    grancool_md::run(&mut straight, &pr, &mut Record::default()).unwrap();
    // Stopped at step 1200 (inside the relaxation of 4000), restored, run on.
    let mut first = Engine::new(p0, b, params(&pr)).unwrap();
    let mut obs = Record {
        keep_at: Some(1200),
        ..Record::default()
    };
    assert!(grancool_md::run(&mut first, &pr, &mut obs).is_err());
    let state = obs.kept.expect("a state at step 1200");
    assert_eq!(state.step, 1200);
    let mut resumed = Engine::from_state(state, b, params(&pr)).unwrap();
    grancool_md::run(&mut resumed, &pr, &mut Record::default()).unwrap();
    assert_eq!(bits(&resumed), bits(&straight));
    assert_eq!(resumed.n_steps(), straight.n_steps());
}
