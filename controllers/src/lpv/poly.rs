//! K = Y⁻¹X with X, Y matrix polynomials in z⁻¹ (Y monic, Y₀ = I), and the
//! SDP's variable layout.

use super::{CMat, C64};
use nalgebra::DMatrix;

/// An LTI controller K(z) = Y(z)⁻¹ X(z), X(z) = Σᵢ Xᵢ z⁻ⁱ, Y(z) = I + Σ_{i≥1} Yᵢ z⁻ⁱ,
/// i = 0…n, m×m real coefficients (unit of X: command per measurement).
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    /// X₀ … Xₙ.
    pub x: Vec<DMatrix<f64>>,
    /// Y₀ … Yₙ (Y₀ = I).
    pub y: Vec<DMatrix<f64>>,
}

impl Controller {
    /// K = 0 of order n and size m (X = 0, Y = I).
    pub fn zero(m: usize, n: usize) -> Self {
        let mut y = vec![DMatrix::zeros(m, m); n + 1];
        y[0] = DMatrix::identity(m, m);
        Controller {
            x: vec![DMatrix::zeros(m, m); n + 1],
            y,
        }
    }

    /// Order n.
    pub fn order(&self) -> usize {
        self.x.len() - 1
    }

    /// Size m.
    pub fn size(&self) -> usize {
        self.x[0].nrows()
    }

    fn eval(c: &[DMatrix<f64>], omega: f64) -> CMat {
        let m = c[0].nrows();
        let mut out = CMat::zeros(m, m);
        for (i, ci) in c.iter().enumerate() {
            let zi = C64::from_polar(1.0, -omega * i as f64);
            for a in 0..m {
                for b in 0..m {
                    out[(a, b)] += zi * ci[(a, b)];
                }
            }
        }
        out
    }

    /// X(e^{jω}).
    pub fn x_at(&self, omega: f64) -> CMat {
        Self::eval(&self.x, omega)
    }

    /// Y(e^{jω}).
    pub fn y_at(&self, omega: f64) -> CMat {
        Self::eval(&self.y, omega)
    }

    /// K(e^{jω}) = Y⁻¹X (None where Y is singular).
    pub fn k_at(&self, omega: f64) -> Option<CMat> {
        self.y_at(omega).lu().solve(&self.x_at(omega))
    }

    /// X scaled by `s` (from the design's scaled units to physical ones).
    pub fn scaled_x(&self, s: f64) -> Self {
        Controller {
            x: self.x.iter().map(|m| m * s).collect(),
            y: self.y.clone(),
        }
    }

    /// The poles of K (roots of det(zⁿ Y(z))): eigenvalues of the block
    /// companion matrix of Y. The largest modulus tells whether K is stable
    /// (+∞ where the eigenvalue iteration did not converge).
    pub fn pole_moduli(&self) -> Vec<f64> {
        let (m, n) = (self.size(), self.order());
        if n == 0 {
            return Vec::new();
        }
        let mut comp = DMatrix::<f64>::zeros(m * n, m * n);
        for i in 0..n {
            // first block row: −Y₁ … −Yₙ
            let yi = &self.y[i + 1];
            for a in 0..m {
                for b in 0..m {
                    comp[(a, i * m + b)] = -yi[(a, b)];
                }
            }
            if i + 1 < n {
                for a in 0..m {
                    comp[((i + 1) * m + a, i * m + a)] = 1.0;
                }
            }
        }
        // [`super::eig`]: nalgebra's own QR loops for ever on a zero Y
        // (static K of size ≥ 3). Not converged: +∞, the unstable reading.
        match super::eig::eigenvalues(&comp) {
            Ok(l) => l.iter().map(|l| l.norm()).collect(),
            Err(_) => vec![f64::INFINITY; m * n],
        }
    }
}

/// Where each real decision variable sits in the SDP vector:
/// `[t, X₀ (row-major) … Xₙ, Y₁ … Yₙ, extra…]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Controller size m.
    pub m: usize,
    /// Order n.
    pub n: usize,
}

impl Layout {
    /// Index of t (= η⁻²).
    pub const T: usize = 0;

    /// Index of Xᵢ(a, b).
    pub fn x(&self, i: usize, a: usize, b: usize) -> usize {
        1 + (i * self.m + a) * self.m + b
    }

    /// Index of Yᵢ(a, b), i ≥ 1.
    pub fn y(&self, i: usize, a: usize, b: usize) -> usize {
        1 + (self.n + 1) * self.m * self.m + ((i - 1) * self.m + a) * self.m + b
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        1 + (2 * self.n + 1) * self.m * self.m
    }

    /// Never empty (t is always there).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The controller in a solution vector.
    pub fn controller(&self, sol: &[f64]) -> Controller {
        let mut k = Controller::zero(self.m, self.n);
        for i in 0..=self.n {
            for a in 0..self.m {
                for b in 0..self.m {
                    k.x[i][(a, b)] = sol[self.x(i, a, b)];
                    if i >= 1 {
                        k.y[i][(a, b)] = sol[self.y(i, a, b)];
                    }
                }
            }
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poles_of_a_scalar_y_are_its_roots() {
        // Y(z) = 1 − 1.5 z⁻¹ + 0.56 z⁻² = (1 − 0.7z⁻¹)(1 − 0.8z⁻¹)
        let mut k = Controller::zero(1, 2);
        k.y[1][(0, 0)] = -1.5;
        k.y[2][(0, 0)] = 0.56;
        let mut p = k.pole_moduli();
        p.sort_by(|a, b| a.total_cmp(b));
        assert!((p[0] - 0.7).abs() < 1e-12 && (p[1] - 0.8).abs() < 1e-12);
        let l = Layout { m: 3, n: 4 };
        assert_eq!(l.len(), 1 + 9 * 9);
        assert_eq!(l.y(4, 2, 2), l.len() - 1);
        assert_eq!(l.x(4, 2, 2) + 1, l.y(1, 0, 0));
    }
}
