//! Worst phase error |arg ORA(α)(jω) − α·90°| over 0.1–10 rad/s for the paper's ORA (N = 2,
//! band 1e-2..1e2), as a function of α.
//!
//! `cargo run --release -p krigopt-microgrid --example ora_phase`

use krigopt_microgrid::ora::Oustaloup;

fn main() {
    for i in 1..=10 {
        let a = i as f64 / 10.0;
        let o = Oustaloup::new(a, 2, 1e-2, 1e2);
        let worst = (0..=400)
            .map(|k| {
                let w = 10f64.powf(-1.0 + k as f64 / 200.0);
                (o.response(w).arg().to_degrees() - 90.0 * a).abs()
            })
            .fold(0.0, f64::max);
        println!("alpha {a:.1}: worst phase error {worst:.3} deg");
    }
}
