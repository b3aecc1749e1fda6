//! What a row of the scaling table measures: an enum in code, its name a
//! string in the file (`scaling/1`, docs/schemas.md). Quantities of one
//! length estimator carry the estimator's column name (`alpha_late_l_v`).

use std::fmt;

use grancool_core::estimator::{Fits, columns};

/// A quantity of the scaling table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quantity {
    /// The paper's L_v ~ t^alpha over the configured window.
    Alpha,
    /// The same fit on another estimator (`alpha_<column>`).
    AlphaOf(&'static str),
    /// Largest minus smallest exponent of the velocity estimators.
    AlphaSpread,
    /// L = L0 + A t^alpha (`alpha_offset_<column>`).
    AlphaOffset(&'static str),
    /// The power law over a window chosen from the data (`alpha_auto_<column>`).
    AlphaAuto(&'static str),
    /// The power law over the late window (`alpha_late_<column>`).
    AlphaLate(&'static str),
    /// The effective exponent extrapolated to 1 / L = 0 (`alpha_inf_<column>`).
    AlphaInf(&'static str),
    /// The slope of that extrapolation (`alpha_inf_slope_<column>`).
    AlphaInfSlope(&'static str),
    /// The late-window verdict on 1/3, in errors (`verdict_<column>`).
    Verdict(&'static str),
    /// d ln L_v / d ln t at each midpoint.
    LocalAlpha,
    /// d ln(L_v,norm − L0) / d ln t.
    LocalAlphaOffsetLvNorm,
    /// Geometric mean of L_v over runs, per time.
    LvGeomean,
    /// Collapse quality of C(r / L_v).
    CollapseC,
    /// Collapse quality of S(k L_v) L_v^-3.
    CollapseS,
    /// The exponent that collapses C best.
    AlphaCollapse,
    /// The Porod tail's exponent.
    PorodExponent,
    /// Haff's law: tau.
    HaffTau,
    /// Haff's law: t0.
    HaffT0,
    /// When T leaves Haff's law.
    HaffTLeave,
}

/// The quantities without an estimator, with their names.
const PLAIN: [(Quantity, &str); 11] = [
    (Quantity::Alpha, "alpha"),
    (Quantity::AlphaSpread, "alpha_spread"),
    (Quantity::LocalAlpha, "local_alpha"),
    (
        Quantity::LocalAlphaOffsetLvNorm,
        "local_alpha_offset_l_v_norm",
    ),
    (Quantity::LvGeomean, "l_v_geomean"),
    (Quantity::CollapseC, "collapse_c"),
    (Quantity::CollapseS, "collapse_s"),
    (Quantity::AlphaCollapse, "alpha_collapse"),
    (Quantity::PorodExponent, "porod_exponent"),
    (Quantity::HaffTau, "haff_tau"),
    (Quantity::HaffT0, "haff_t0"),
];

/// The estimator-named families: prefix, constructor, which estimators
/// have it (the registry's fits, grancool_core::estimator).
type Family = (
    &'static str,
    fn(&'static str) -> Quantity,
    fn(&Fits) -> bool,
);
const FAMILIES: [Family; 7] = [
    // Longest prefixes first: `alpha_inf_slope_` before `alpha_inf_`.
    ("alpha_inf_slope_", Quantity::AlphaInfSlope, |f| {
        f.extrapolated
    }),
    ("alpha_inf_", Quantity::AlphaInf, |f| f.extrapolated),
    ("alpha_offset_", Quantity::AlphaOffset, |f| f.offset),
    ("alpha_auto_", Quantity::AlphaAuto, |f| f.auto),
    ("alpha_late_", Quantity::AlphaLate, |f| f.late),
    ("verdict_", Quantity::Verdict, |f| f.verdict),
    ("alpha_", Quantity::AlphaOf, |f| f.window),
];

impl Quantity {
    /// The name in the file.
    pub fn name(&self) -> String {
        let family = |prefix: &str, col: &str| format!("{prefix}{col}");
        match *self {
            Quantity::AlphaOf(c) => family("alpha_", c),
            Quantity::AlphaOffset(c) => family("alpha_offset_", c),
            Quantity::AlphaAuto(c) => family("alpha_auto_", c),
            Quantity::AlphaLate(c) => family("alpha_late_", c),
            Quantity::AlphaInf(c) => family("alpha_inf_", c),
            Quantity::AlphaInfSlope(c) => family("alpha_inf_slope_", c),
            Quantity::Verdict(c) => family("verdict_", c),
            Quantity::HaffTLeave => "haff_t_leave".into(),
            q => PLAIN
                .iter()
                .find(|(p, _)| *p == q)
                .map(|(_, n)| (*n).to_string())
                .unwrap_or_default(),
        }
    }

    /// The quantity of a name in the file; None for a name the analysis
    /// never writes.
    pub fn parse(name: &str) -> Option<Quantity> {
        if name == "haff_t_leave" {
            return Some(Quantity::HaffTLeave);
        }
        if let Some((q, _)) = PLAIN.iter().find(|(_, n)| *n == name) {
            return Some(*q);
        }
        FAMILIES.iter().find_map(|(prefix, make, pick)| {
            let col = name.strip_prefix(prefix)?;
            columns(pick).into_iter().find(|c| *c == col).map(make)
        })
    }

    /// Every quantity the analysis can write.
    pub fn all() -> Vec<Quantity> {
        let mut v: Vec<Quantity> = PLAIN.iter().map(|p| p.0).collect();
        v.push(Quantity::HaffTLeave);
        for (_, make, pick) in FAMILIES {
            v.extend(columns(pick).into_iter().map(make));
        }
        v
    }

    /// The estimator a quantity is of, if it is one of a family.
    pub fn estimator(&self) -> Option<&'static str> {
        match *self {
            Quantity::AlphaOf(c)
            | Quantity::AlphaOffset(c)
            | Quantity::AlphaAuto(c)
            | Quantity::AlphaLate(c)
            | Quantity::AlphaInf(c)
            | Quantity::AlphaInfSlope(c)
            | Quantity::Verdict(c) => Some(c),
            _ => None,
        }
    }
}

impl fmt::Display for Quantity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(&self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_reads_back_as_its_quantity_and_no_two_share_a_name() {
        let all = Quantity::all();
        let mut names: Vec<String> = all.iter().map(Quantity::name).collect();
        for (q, n) in all.iter().zip(&names) {
            assert_eq!(Quantity::parse(n), Some(*q), "{n}");
            assert!(!n.is_empty());
        }
        names.sort();
        let before = names.len();
        names.dedup();
        assert_eq!(names.len(), before, "a name twice");
        assert!(before >= 40, "{before} quantities");
        for bad in ["alpha_l_q", "alpha_late_", "verdict_l_rho", "Alpha", ""] {
            assert_eq!(Quantity::parse(bad), None, "{bad}");
        }
        assert_eq!(format!("{:<8}|", Quantity::Alpha), "alpha   |");
    }
}
