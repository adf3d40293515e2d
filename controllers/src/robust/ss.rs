//! Continuous-time state-space models (A, B, C, D) and their frequency response.

use nalgebra::{Complex, DMatrix};

/// A continuous-time LTI model ẋ = A x + B u, y = C x + D u.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// A, n×n.
    pub a: DMatrix<f64>,
    /// B, n×m.
    pub b: DMatrix<f64>,
    /// C, p×n.
    pub c: DMatrix<f64>,
    /// D, p×m.
    pub d: DMatrix<f64>,
}

impl StateSpace {
    /// Build, checking shapes.
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>, c: DMatrix<f64>, d: DMatrix<f64>) -> Option<Self> {
        let n = a.nrows();
        let ok = a.ncols() == n
            && b.nrows() == n
            && c.ncols() == n
            && d.nrows() == c.nrows()
            && d.ncols() == b.ncols();
        ok.then_some(StateSpace { a, b, c, d })
    }
    /// States.
    pub fn n(&self) -> usize {
        self.a.nrows()
    }
    /// Inputs.
    pub fn m(&self) -> usize {
        self.b.ncols()
    }
    /// Outputs.
    pub fn p(&self) -> usize {
        self.c.nrows()
    }

    /// G(jω) = C (jωI − A)⁻¹ B + D (None if jω is a pole).
    pub fn freq(&self, omega: f64) -> Option<DMatrix<Complex<f64>>> {
        let n = self.n();
        let cplx = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
        let mut s = -cplx(&self.a);
        for i in 0..n {
            s[(i, i)] += Complex::new(0.0, omega);
        }
        let x = s.lu().solve(&cplx(&self.b))?;
        Some(cplx(&self.c) * x + cplx(&self.d))
    }

    /// Largest singular value of G(jω) (∞ at a pole).
    pub fn sigma_max(&self, omega: f64) -> f64 {
        match self.freq(omega) {
            Some(g) => g.singular_values().max(),
            None => f64::INFINITY,
        }
    }

    /// Is A Hurwitz?
    pub fn is_stable(&self) -> bool {
        max_real_eig(&self.a) < 0.0
    }

    /// Series connection `other · self` (self's output feeds other's input).
    pub fn then(&self, other: &StateSpace) -> Option<StateSpace> {
        let (n1, n2) = (self.n(), other.n());
        if other.m() != self.p() {
            return None;
        }
        let mut a = DMatrix::zeros(n1 + n2, n1 + n2);
        a.view_mut((0, 0), (n1, n1)).copy_from(&self.a);
        a.view_mut((n1, 0), (n2, n1))
            .copy_from(&(&other.b * &self.c));
        a.view_mut((n1, n1), (n2, n2)).copy_from(&other.a);
        let mut b = DMatrix::zeros(n1 + n2, self.m());
        b.view_mut((0, 0), (n1, self.m())).copy_from(&self.b);
        b.view_mut((n1, 0), (n2, self.m()))
            .copy_from(&(&other.b * &self.d));
        let mut c = DMatrix::zeros(other.p(), n1 + n2);
        c.view_mut((0, 0), (other.p(), n1))
            .copy_from(&(&other.d * &self.c));
        c.view_mut((0, n1), (other.p(), n2)).copy_from(&other.c);
        StateSpace::new(a, b, c, &other.d * &self.d)
    }
}

/// Largest real part of the eigenvalues of a square matrix.
pub fn max_real_eig(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max)
}
