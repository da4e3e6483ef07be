use krigopt_microgrid::{Config, Model};
use krigopt_paper::paper;
use std::time::Instant;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sets: serde_json::Value = serde_json::from_str(args.get(1).map(|s| s.as_str()).unwrap_or("{}")).unwrap();
    let k: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(64);
    let seeds: Vec<u64> = (0..k as u64).map(|i| krigopt::optimizer::replicate_seed(0xca11b, 0, i)).collect();
    let t0 = Instant::now();
    let mut s2 = 0.0; let mut n = 0.0;
    for c in ["pid", "fopid"] {
        for row in ["exp","gauss","lin","spherical","spline","ga"] {
            let mut m = sets.as_object().unwrap().clone();
            m.insert("controller".into(), c.into());
            let cfg = Config::from_json_value(serde_json::Value::Object(m)).unwrap();
            let x = paper::table3(row, c).unwrap();
            let jp = paper::table2(row, c).unwrap().j_min;
            let model = Model::new(&cfg, x).unwrap();
            let outs = krigopt_microgrid::simulate_many_model(&model, &seeds);
            let js: Vec<f64> = outs.iter().map(|o| o.j).collect();
            let mean = js.iter().sum::<f64>() / k as f64;
            let sd = (js.iter().map(|j| (j-mean).powi(2)).sum::<f64>() / (k as f64 - 1.0)).sqrt();
            let unst = outs.iter().filter(|o| o.unstable).count();
            let isu = outs.iter().map(|o| o.isu).sum::<f64>()/k as f64;
            let r = (mean/jp).ln().clamp(-(1e3f64).ln(), (1e3f64).ln());
            s2 += r*r; n += 1.0;
            println!("{c:5} {row:9} J {mean:.5e} sd1 {sd:.2e} cv_mean {:.3} unst {unst} isu {isu:.2} paper {jp:.5} logr {r:+.3}", sd/mean/(k as f64).sqrt());
        }
    }
    println!("RMS log ratio {:.4}   ({:.2} s)", (s2/n).sqrt(), t0.elapsed().as_secs_f64());
}
