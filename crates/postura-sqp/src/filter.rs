//! The Fletcher–Leyffer filter on (f, v) pairs (Sec. III-B).

/// A set of (cost, violation) pairs, none dominating another.
///
/// A pair (f, v) is acceptable to an entry (f_i, v_i) if it improves the violation,
/// v ≤ (1 − γ) v_i with v < v_i, or the cost, f < f_i − γ v. It is acceptable to the
/// filter if it is acceptable to every entry and below the violation ceiling.
#[derive(Clone, Debug)]
pub struct Filter {
    entries: Vec<(f64, f64)>,
    margin: f64,
    max_violation: f64,
}

impl Filter {
    /// An empty filter with margin γ and a violation ceiling (steps above it are refused).
    pub fn new(margin: f64, max_violation: f64) -> Self {
        Self {
            entries: Vec::new(),
            margin,
            max_violation,
        }
    }
    /// Empties the filter and sets a new violation ceiling.
    pub fn reset(&mut self, max_violation: f64) {
        self.entries.clear();
        self.max_violation = max_violation;
    }
    /// The entries.
    pub fn entries(&self) -> &[(f64, f64)] {
        &self.entries
    }
    fn acceptable_to(&self, (f, v): (f64, f64), (fi, vi): (f64, f64)) -> bool {
        (v <= (1.0 - self.margin) * vi && v < vi) || f < fi - self.margin * v
    }
    /// Whether (f, v) is acceptable to the filter.
    pub fn accepts(&self, f: f64, v: f64) -> bool {
        f.is_finite()
            && v.is_finite()
            && v <= self.max_violation
            && self.entries.iter().all(|&e| self.acceptable_to((f, v), e))
    }
    /// Whether (f, v) is acceptable to the filter augmented with the current pair `current`.
    pub fn accepts_with(&self, f: f64, v: f64, current: (f64, f64)) -> bool {
        self.accepts(f, v) && self.acceptable_to((f, v), current)
    }
    /// Adds (f, v), removing the entries it dominates (f ≤ f_i and v ≤ v_i).
    pub fn add(&mut self, f: f64, v: f64) {
        self.entries.retain(|&(fi, vi)| !(f <= fi && v <= vi));
        self.entries.push((f, v));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dominance_and_acceptance() {
        let mut f = Filter::new(1e-5, 10.0);
        assert!(f.accepts(1.0, 1.0));
        f.add(1.0, 1.0);
        assert!(!f.accepts(1.0, 1.0), "the same pair is not an improvement");
        assert!(f.accepts(2.0, 0.5), "less violation");
        assert!(f.accepts(0.5, 1.0), "less cost");
        assert!(!f.accepts(2.0, 2.0));
        assert!(!f.accepts(0.0, 11.0), "above the ceiling");
        f.add(0.5, 0.5);
        assert_eq!(f.entries().len(), 1, "(1,1) is dominated by (0.5,0.5)");
        // The current pair counts as an entry for the trial.
        assert!(f.accepts(0.4, 0.6));
        assert!(!f.accepts_with(0.4, 0.6, (0.3, 0.6)));
        // Feasible entries demand a strict decrease of the cost.
        let mut g = Filter::new(1e-5, 10.0);
        g.add(1.0, 0.0);
        assert!(!g.accepts(1.0, 0.0));
        assert!(g.accepts(0.9, 0.0));
    }
}
