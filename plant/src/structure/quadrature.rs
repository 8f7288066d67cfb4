//! Piecewise Gauss–Legendre quadrature along a beam (docs/model.md §5).

use std::f64::consts::PI;

/// Gauss–Legendre nodes and weights on [−1, 1] for `p` points (Newton on Pₚ, Golub-free).
pub fn gauss_legendre(p: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = vec![0.0; p];
    let mut weights = vec![0.0; p];
    for i in 0..p {
        let mut x = (PI * (i as f64 + 0.75) / (p as f64 + 0.5)).cos();
        for _ in 0..100 {
            let (value, slope) = legendre(p, x);
            let dx = value / slope;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        let (_, slope) = legendre(p, x);
        nodes[p - 1 - i] = x;
        weights[p - 1 - i] = 2.0 / ((1.0 - x * x) * slope * slope);
    }
    (nodes, weights)
}

/// Pₚ(x) and Pₚ′(x) by the three-term recurrence.
fn legendre(p: usize, x: f64) -> (f64, f64) {
    let (mut prev, mut value) = (1.0, x);
    if p == 0 {
        return (1.0, 0.0);
    }
    for k in 2..=p {
        let k = k as f64;
        let next = ((2.0 * k - 1.0) * x * value - (k - 1.0) * prev) / k;
        prev = value;
        value = next;
    }
    let slope = p as f64 * (x * value - prev) / (x * x - 1.0);
    (value, slope)
}

/// A quadrature rule along a beam: stations x (m) and weights (m).
#[derive(Clone, Debug)]
pub struct BeamRule {
    /// Stations along the beam axis, m.
    pub x: Vec<f64>,
    /// Weights, m (they add up to the length covered).
    pub w: Vec<f64>,
}

/// Quadrature settings shared by the mass, stiffness and (later) aerodynamic integrals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadratureOptions {
    /// Gauss points per sub-interval.
    pub gauss_points: usize,
    /// Sub-intervals per beam length (each table interval gets its share, at least one);
    /// `None` chooses 3n + 4 for n shape functions, which resolves the highest products.
    pub subintervals_per_length: Option<usize>,
}

impl Default for QuadratureOptions {
    fn default() -> Self {
        Self { gauss_points: 8, subintervals_per_length: None }
    }
}

impl QuadratureOptions {
    /// The default rule of the aerodynamic strips: 2 Gauss points per sub-interval (the trim
    /// agrees to nine digits with six points on twice the sub-intervals).
    pub fn aerodynamic() -> Self {
        Self { gauss_points: 2, subintervals_per_length: None }
    }

    /// The sub-interval count per length actually used for `n` shape functions.
    pub fn subintervals_for(&self, n: usize) -> usize {
        self.subintervals_per_length.unwrap_or(3 * n + 4)
    }
}

/// The rule over the fractions `breaks` (0 = root, 1 = tip) of a beam of `length`: Gauss
/// points on each interval between consecutive breaks, the interval split into sub-intervals
/// so that there are about `per_length` of them per beam length.
pub fn beam_rule(breaks: &[f64], length: f64, per_length: usize, gauss_points: usize) -> BeamRule {
    let (nodes, weights) = gauss_legendre(gauss_points);
    let mut rule = BeamRule { x: Vec::new(), w: Vec::new() };
    for pair in breaks.windows(2) {
        let (a, b) = (pair[0] * length, pair[1] * length);
        let pieces = ((pair[1] - pair[0]) * per_length as f64).ceil().max(1.0) as usize;
        let h = (b - a) / pieces as f64;
        for k in 0..pieces {
            let mid = a + (k as f64 + 0.5) * h;
            for (t, w) in nodes.iter().zip(&weights) {
                rule.x.push(mid + 0.5 * h * t);
                rule.w.push(0.5 * h * w);
            }
        }
    }
    rule
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_rule_integrates_polynomials_of_degree_2p_minus_1_exactly() {
        for p in 1..=12 {
            let (x, w) = gauss_legendre(p);
            for degree in 0..2 * p {
                let integral: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(degree as i32)).sum();
                let exact = if degree % 2 == 1 { 0.0 } else { 2.0 / (degree as f64 + 1.0) };
                assert!((integral - exact).abs() < 1e-14, "p={p} degree={degree}");
            }
        }
    }

    #[test]
    fn beam_rule_covers_the_beam_and_integrates_sines() {
        let rule = beam_rule(&[0.0, 0.3, 1.0], 12.0, 20, 8);
        let length: f64 = rule.w.iter().sum();
        assert!((length - 12.0).abs() < 1e-13);
        let k = 7.0 * std::f64::consts::PI / 12.0;
        let integral: f64 = rule.x.iter().zip(&rule.w).map(|(x, w)| w * (k * x).sin().powi(2)).sum();
        assert!((integral - 6.0).abs() < 1e-12);
    }
}
