//! `cargo bench --bench corpus`: corpus datapoints per second on 2 threads, with
//! experiments/pretrain.yaml's settings on its first 40 objects (target at least 2,000/s).

use std::path::Path;
use std::time::Instant;

use orchestrate::dataset::corpus::corpus;
use orchestrate::spec;
use orchestrate::stages::Experiment;

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let exp: Experiment = spec::load(Path::new("experiments/pretrain.yaml"), &[])
        .unwrap()
        .remove(0)
        .experiment;
    let mut spec = exp.pretrain.expect("pretrain.yaml pretrains").corpus;
    spec.objects = 40;
    let mut rates = Vec::new();
    let mut last = (0, 0, 0);
    for _ in 0..3 {
        let start = Instant::now();
        let (points, records) = corpus(&spec, exp.seed, &|_| {}).unwrap();
        rates.push(points.len() as f64 / start.elapsed().as_secs_f64());
        let positives = points.iter().filter(|p| p.label > 0.002).count();
        let grasps: usize = records.iter().map(|r| r.grasps).sum();
        last = (points.len(), positives, grasps);
    }
    rates.sort_by(f64::total_cmp);
    let (n, positives, grasps) = last;
    println!(
        "corpus: {:.0} datapoints/s on 2 threads (median of 3; {n} datapoints from 40 objects, \
         {grasps} grasps, {:.1}% positive); target >= 2000/s",
        rates[1],
        100.0 * positives as f64 / n as f64
    );
}
