//! The length estimators, defined once: each column of the lengths table
//! (schema lengths/3), what it measures in words, and which fits the
//! ensemble analysis makes of it. grancool-correlate measures them,
//! grancool-pipeline writes and reads their columns, grancool-scaling fits
//! them, and the report and the study name them by their words. Every
//! length is in R1 (core diameters).

/// The coarse-grained field a length is measured on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// The velocity field (the paper's).
    V,
    /// The velocity field with void cells masked out.
    Vm,
    /// The density field.
    Rho,
}

impl Field {
    /// Every field, in the lengths table's order.
    pub const ALL: [Field; 3] = [Field::V, Field::Vm, Field::Rho];

    /// The column prefix: `l_<prefix>`, `amp_<prefix>`.
    pub fn prefix(self) -> &'static str {
        match self {
            Field::V => "v",
            Field::Vm => "vm",
            Field::Rho => "rho",
        }
    }
}

/// What of the field's shell-averaged C(r) and S(k) a length reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Where C first falls to 1/2 (the paper's L_v on the velocity field).
    Half,
    /// C's first zero.
    Zero,
    /// ∫ C dr up to its first zero.
    Integral,
    /// 2π / ⟨k⟩ of S.
    KMoment,
    /// Where C / A falls to 1/2, A = C(0+).
    Norm,
}

impl Measure {
    /// Every measure, in the lengths table's order.
    pub const ALL: [Measure; 5] = [
        Measure::Half,
        Measure::Zero,
        Measure::Integral,
        Measure::KMoment,
        Measure::Norm,
    ];

    /// The column suffix after `l_<field>`.
    pub fn suffix(self) -> &'static str {
        match self {
            Measure::Half => "",
            Measure::Zero => "_zero",
            Measure::Integral => "_int",
            Measure::KMoment => "_k",
            Measure::Norm => "_norm",
        }
    }
}

/// The fits the ensemble analysis makes of a length.
// Each bool is one independent fit.
#[allow(clippy::struct_excessive_bools)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fits {
    /// Over the configured window as `alpha_<column>` (the paper's `l_v`
    /// has it as the headline `alpha`, not here).
    pub window: bool,
    /// Over a window chosen from the data (`alpha_auto_<column>`).
    pub auto: bool,
    /// Over the late window (`alpha_late_<column>`).
    pub late: bool,
    /// With a finite initial length, L0 + A t^alpha (`alpha_offset_*`).
    pub offset: bool,
    /// Its late local exponents extrapolated to 1 / L = 0 (`alpha_inf_*`).
    pub extrapolated: bool,
    /// A verdict on 1/3 over its late window (`verdict_<column>`).
    pub verdict: bool,
}

/// One length estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Estimator {
    pub field: Field,
    pub measure: Measure,
    /// Its column in the lengths table.
    pub column: &'static str,
    /// In words, for figures and tables.
    pub words: &'static str,
    pub fits: Fits,
}

/// No fit: measured and written only.
const NONE: Fits = Fits {
    window: false,
    auto: false,
    late: false,
    offset: false,
    extrapolated: false,
    verdict: false,
};
/// Over the configured and the late window.
const WINDOWS: Fits = Fits {
    window: true,
    late: true,
    ..NONE
};
/// Besides, over a window from the data and with an offset.
const MORE: Fits = Fits {
    auto: true,
    offset: true,
    ..WINDOWS
};
/// Every fit and the verdict.
const ALL: Fits = Fits {
    extrapolated: true,
    verdict: true,
    ..MORE
};
/// The paper's L_v: its configured window's fit is the headline `alpha`.
const PAPER: Fits = Fits {
    window: false,
    ..ALL
};

const fn e(
    field: Field,
    measure: Measure,
    column: &'static str,
    words: &'static str,
    fits: Fits,
) -> Estimator {
    Estimator {
        field,
        measure,
        column,
        words,
        fits,
    }
}

/// Every length of the lengths table, field by field, measure by measure.
pub const ESTIMATORS: [Estimator; 15] = [
    e(Field::V, Measure::Half, "l_v", "L_v (C = 1/2)", PAPER),
    e(
        Field::V,
        Measure::Zero,
        "l_v_zero",
        "first zero of C",
        WINDOWS,
    ),
    e(
        Field::V,
        Measure::Integral,
        "l_v_int",
        "integral of C",
        WINDOWS,
    ),
    e(Field::V, Measure::KMoment, "l_v_k", "2π / ⟨k⟩", WINDOWS),
    e(
        Field::V,
        Measure::Norm,
        "l_v_norm",
        "L_v,norm (C/A = 1/2)",
        ALL,
    ),
    e(
        Field::Vm,
        Measure::Half,
        "l_vm",
        "L_vm (masked C = 1/2)",
        WINDOWS,
    ),
    e(
        Field::Vm,
        Measure::Zero,
        "l_vm_zero",
        "first zero of masked C",
        WINDOWS,
    ),
    e(
        Field::Vm,
        Measure::Integral,
        "l_vm_int",
        "integral of masked C",
        WINDOWS,
    ),
    e(
        Field::Vm,
        Measure::KMoment,
        "l_vm_k",
        "2π / ⟨k⟩ of masked S",
        NONE,
    ),
    e(
        Field::Vm,
        Measure::Norm,
        "l_vm_norm",
        "L_vm,norm (masked C/A = 1/2)",
        MORE,
    ),
    e(
        Field::Rho,
        Measure::Half,
        "l_rho",
        "L_ρ (density C = 1/2)",
        NONE,
    ),
    e(
        Field::Rho,
        Measure::Zero,
        "l_rho_zero",
        "first zero of density C",
        NONE,
    ),
    e(
        Field::Rho,
        Measure::Integral,
        "l_rho_int",
        "integral of density C",
        NONE,
    ),
    e(
        Field::Rho,
        Measure::KMoment,
        "l_rho_k",
        "2π / ⟨k⟩ of S_ρ (density)",
        WINDOWS,
    ),
    e(
        Field::Rho,
        Measure::Norm,
        "l_rho_norm",
        "L_ρ,norm (density C/A = 1/2)",
        NONE,
    ),
];

/// The estimator of a column.
pub fn estimator(column: &str) -> Option<&'static Estimator> {
    ESTIMATORS.iter().find(|e| e.column == column)
}

/// A column in words (the column itself where it is no estimator's).
pub fn words(column: &str) -> &str {
    estimator(column).map_or(column, |e| e.words)
}

/// The columns of the estimators whose fits pass `pick`, in table order.
pub fn columns(pick: impl Fn(&Fits) -> bool) -> Vec<&'static str> {
    ESTIMATORS
        .iter()
        .filter(|e| pick(&e.fits))
        .map(|e| e.column)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each column is its field's prefix and its measure's suffix, once.
    #[test]
    fn every_column_is_named_by_its_field_and_measure_once() {
        for e in &ESTIMATORS {
            assert_eq!(
                e.column,
                format!("l_{}{}", e.field.prefix(), e.measure.suffix())
            );
        }
        let n = Field::ALL.len() * Measure::ALL.len();
        let mut cols: Vec<&str> = ESTIMATORS.iter().map(|e| e.column).collect();
        cols.sort_unstable();
        cols.dedup();
        assert_eq!(cols.len(), n);
        assert_eq!(words("l_v_norm"), "L_v,norm (C/A = 1/2)");
        assert_eq!(words("t"), "t");
    }
}
