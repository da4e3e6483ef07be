//! Oustaloup's recursive approximation (ORA) of s^α and the first-order sections the controller is
//! built from.
//!
//! Oustaloup, Levron, Mathieu & Nanot, "Frequency-band complex noninteger differentiator:
//! characterization and synthesis", IEEE TCAS-I 47(1), 2000; in the paper's notation (eqs. 3–4):
//!
//! s^α ≈ K·∏_{k=−N..N} (s + ω'_k)/(s + ω_k),
//! ω'_k = ω_b·(ω_h/ω_b)^((k+N+½(1−α))/(2N+1)),  ω_k = ω_b·(ω_h/ω_b)^((k+N+½(1+α))/(2N+1)),
//! K = ω_h^α.
//!
//! The filter is realised as a cascade of first-order sections (s+z)/(s+p) = 1 + (z−p)/(s+p),
//! never as an expanded polynomial: for N = 2 the polynomial coefficients span about 1e-10..1e10
//! and a companion-form realisation loses most of its digits (docs/microgrid-notes.md §E.3).

/// A first-order section with state x and input v:
/// x' = a·x + v, output = c·x + d·v (transfer function d + c/(s − a)).
///
/// - ORA factor (s+z)/(s+p): a = −p, c = z − p, d = 1.
/// - integrator 1/s: a = 0, c = 1, d = 0.
/// - filtered differentiator s·N/(s+N) = N − N²/(s+N): a = −N, c = −N², d = N.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    pub a: f64,
    pub c: f64,
    pub d: f64,
}

impl Section {
    /// The ORA factor (s + z)/(s + p).
    pub fn zero_pole(z: f64, p: f64) -> Self {
        Section {
            a: -p,
            c: z - p,
            d: 1.0,
        }
    }

    /// A pure integrator 1/s.
    pub fn integrator() -> Self {
        Section {
            a: 0.0,
            c: 1.0,
            d: 0.0,
        }
    }

    /// The band-limited differentiator s·N/(s+N) (Simulink PID's filtered derivative form).
    pub fn filtered_derivative(n: f64) -> Self {
        Section {
            a: -n,
            c: -n * n,
            d: n,
        }
    }

    /// Whether this section is a pure integrator (infinite DC gain).
    pub fn is_integrator(&self) -> bool {
        self.a == 0.0
    }

    /// DC gain d − c/a (only for a ≠ 0).
    pub fn dc_gain(&self) -> f64 {
        self.d - self.c / self.a
    }

    /// The transfer function at complex frequency s = (re, im): d + c/(s − a).
    pub fn response(&self, s: Complex) -> Complex {
        let den = Complex::new(s.re - self.a, s.im);
        Complex::new(self.d, 0.0) + Complex::new(self.c, 0.0) / den
    }
}

/// The zeros ω'_k and poles ω_k (as positive numbers; the roots are −ω) and gain K of ORA(α).
#[derive(Clone, Debug, PartialEq)]
pub struct Oustaloup {
    pub gain: f64,
    pub zeros: Vec<f64>,
    pub poles: Vec<f64>,
}

impl Oustaloup {
    /// ORA(α) with 2N+1 factors over [ω_b, ω_h] (eqs. 3–4). Intended for |α| ≤ 1.
    pub fn new(alpha: f64, n: u32, omega_b: f64, omega_h: f64) -> Self {
        let m = 2 * n as i64 + 1;
        let ratio = omega_h / omega_b;
        let mut zeros = Vec::with_capacity(m as usize);
        let mut poles = Vec::with_capacity(m as usize);
        for k in -(n as i64)..=(n as i64) {
            let base = (k + n as i64) as f64;
            zeros.push(omega_b * ratio.powf((base + 0.5 * (1.0 - alpha)) / m as f64));
            poles.push(omega_b * ratio.powf((base + 0.5 * (1.0 + alpha)) / m as f64));
        }
        Oustaloup {
            gain: omega_h.powf(alpha),
            zeros,
            poles,
        }
    }

    /// The cascade of first-order sections (the gain is applied at the chain input).
    pub fn sections(&self) -> impl Iterator<Item = Section> + '_ {
        self.zeros
            .iter()
            .zip(&self.poles)
            .map(|(&z, &p)| Section::zero_pole(z, p))
    }

    /// H(jω), evaluated factor by factor.
    pub fn response(&self, omega: f64) -> Complex {
        let s = Complex::new(0.0, omega);
        let mut h = Complex::new(self.gain, 0.0);
        for sec in self.sections() {
            h = h * sec.response(s);
        }
        h
    }
}

/// A minimal complex number for frequency responses (tests and diagnostics only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Complex {
    pub re: f64,
    pub im: f64,
}

impl Complex {
    pub fn new(re: f64, im: f64) -> Self {
        Complex { re, im }
    }
    pub fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
    pub fn arg(self) -> f64 {
        self.im.atan2(self.re)
    }
}

impl std::ops::Add for Complex {
    type Output = Complex;
    fn add(self, o: Complex) -> Complex {
        Complex::new(self.re + o.re, self.im + o.im)
    }
}

impl std::ops::Mul for Complex {
    type Output = Complex;
    fn mul(self, o: Complex) -> Complex {
        Complex::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
}

impl std::ops::Div for Complex {
    type Output = Complex;
    fn div(self, o: Complex) -> Complex {
        let den = o.re * o.re + o.im * o.im;
        Complex::new(
            (self.re * o.re + self.im * o.im) / den,
            (self.im * o.re - self.re * o.im) / den,
        )
    }
}
