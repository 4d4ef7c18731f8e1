//! Up-front memory check for the dense storage of the SQP.
//!
//! The solver keeps dense matrices: the constraint Jacobian (`m × n`, twice: current and
//! trial), the quasi-Newton Hessian and its factors (`n × n`, a few), and the QP's
//! working factors (`n × n` and `m × n`), where `n` is the tangent dimension and `m` the
//! number of constraint rows (bounds excluded). A problem whose dense storage would not
//! fit is refused before anything is allocated, with the sizes and the memory needed,
//! instead of exhausting the machine's memory.

/// The default memory budget of one solve: 1 GiB (far above every shipped example and
/// benchmark; a larger problem is refused with the memory it would need).
pub const DEFAULT_MEMORY_BUDGET: u64 = 1 << 30;

/// Dense `n × n` matrices the solver and its QP hold at once (Hessian, its
/// Bunch–Kaufman work, factor and block matrices, inverse factor, QP factors).
const SQUARE_MATRICES: u64 = 8;
/// Dense `m × n` matrices (current and trial Jacobian, the QP's copy and its products).
const RECTANGULAR_MATRICES: u64 = 4;

/// Estimated bytes of dense storage for a problem of tangent dimension `n` with `m`
/// constraint rows (saturating at `u64::MAX`).
pub fn dense_memory_estimate(n: usize, m: usize) -> u64 {
    let (n, m) = (n as u64, m as u64);
    let square = n.saturating_mul(n).saturating_mul(SQUARE_MATRICES);
    let rect = m.saturating_mul(n).saturating_mul(RECTANGULAR_MATRICES);
    square.saturating_add(rect).saturating_mul(8)
}

/// A problem too large for the memory budget.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "problem too large for dense storage: {n} variables (tangent dimension) and {m} \
     constraint rows need about {} of memory, above the budget of {}; raise the memory \
     budget or make the problem smaller",
    human_bytes(*needed),
    human_bytes(*budget)
)]
pub struct TooLarge {
    /// Tangent dimension.
    pub n: usize,
    /// Constraint rows.
    pub m: usize,
    /// Estimated bytes ([`dense_memory_estimate`]).
    pub needed: u64,
    /// The budget in bytes.
    pub budget: u64,
}

/// Checks that a problem of tangent dimension `n` with `m` constraint rows fits in
/// `budget` bytes of dense storage.
pub fn check_memory(n: usize, m: usize, budget: u64) -> Result<(), TooLarge> {
    let needed = dense_memory_estimate(n, m);
    if needed > budget {
        Err(TooLarge {
            n,
            m,
            needed,
            budget,
        })
    } else {
        Ok(())
    }
}

/// Bytes as a short human-readable size (`1.5 GiB`).
pub fn human_bytes(b: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimate_grows_with_sizes_and_saturates() {
        assert_eq!(dense_memory_estimate(0, 0), 0);
        assert_eq!(dense_memory_estimate(10, 0), 8 * 8 * 100);
        assert_eq!(dense_memory_estimate(10, 5), 8 * (8 * 100 + 4 * 50));
        assert_eq!(dense_memory_estimate(usize::MAX, usize::MAX), u64::MAX);
    }

    #[test]
    fn too_large_names_sizes_and_memory() {
        let e = check_memory(5000, 5000, 1 << 30).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("5000 variables") && s.contains("5000 constraint rows"),
            "{s}"
        );
        assert!(s.contains("2.2 GiB") && s.contains("1.0 GiB"), "{s}");
        assert!(check_memory(100, 100, DEFAULT_MEMORY_BUDGET).is_ok());
    }
}
