//! The unit of each column of the result tables, in the simulation's units
//! (docs/physics.md, Units): lengths in core diameters R1, t in
//! R1 √(m / T0), T in T0, energies in k_B T0.

/// The unit of column `name`; "" for a count, a label or a pure number.
pub fn of(name: &str) -> &'static str {
    // `_n` is how many runs a mean is over: a count.
    if name.ends_with("_n") {
        return "";
    }
    // Statistics over runs carry their column's unit.
    let base = ["_mean", "_std", "_err"]
        .iter()
        .find_map(|s| name.strip_suffix(s))
        .unwrap_or(name);
    match base {
        "t" | "dt" | "window_lo" | "window_hi" => "R1 √(m/T0)",
        "r" | "box_l" | "min_distance" | "x" | "y" | "z" | "xu" | "yu" | "zu" => "R1",
        "k" => "1/R1",
        "temperature" => "T0",
        "e_kin" | "e_pot" | "w_friction" | "residual" => "k_B T0",
        "px" | "py" | "pz" => "√(m k_B T0)",
        "vx" | "vy" | "vz" => "√(k_B T0 / m)",
        b if b.starts_with("l_") => "R1",
        _ => "",
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn lengths_times_and_their_statistics_have_units() {
        assert_eq!(super::of("l_v_norm_err"), "R1");
        assert_eq!(super::of("t"), "R1 √(m/T0)");
        assert_eq!(super::of("temperature_mean"), "T0");
        assert_eq!(super::of("k"), "1/R1");
        assert_eq!(super::of("seed"), "");
        assert_eq!(super::of("kurtosis"), "");
        // The run count of a mean is a count, not a length.
        assert_eq!(super::of("l_v_n"), "");
        assert_eq!(super::of("l_v_norm_n"), "");
    }
}
