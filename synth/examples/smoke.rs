//! Generates a small data set and prints a summary (manual check).
fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/tmp/synth_smoke".into());
    let minutes: f64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0);
    let t = std::time::Instant::now();
    let r = carp_synth::synth(&carp_synth::SynthOptions {
        out: out.into(),
        seed: 7,
        logs: 1,
        minutes_per_log: minutes,
        location: std::env::var("LOC").unwrap_or("us-nv-las-vegas-strip".into()),
        agent_density: 1.0,
    })
    .expect("synth");
    println!("{:?} in {:.2}s", r.db_paths, t.elapsed().as_secs_f64());
    let tr = &r.truth[0];
    let n = tr.boxes_per_frame.len();
    println!(
        "frames {n} mean boxes {:.1} tags {} tracks {:?}",
        tr.boxes_per_frame.iter().sum::<u32>() as f64 / n as f64,
        tr.tags.len(),
        tr.tracks_per_category
    );
    let mut counts = std::collections::BTreeMap::new();
    for (_, t) in &tr.tags {
        *counts.entry(t.clone()).or_insert(0) += 1;
    }
    println!("{counts:?}");
    let mut maxv: f64 = 0.0;
    for w in tr.ego.windows(2) {
        maxv = maxv.max(((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])) / 0.05);
    }
    let stat = tr
        .ego
        .windows(2)
        .filter(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) < 0.01)
        .count();
    println!("stationary fraction {:.2}", stat as f64 / n as f64);
    let o = r.map_truth.origin_utm;
    for f in (0..n).step_by(200) {
        let e = tr.ego[f];
        print!("({:.0},{:.0}) ", e[0] - o[0], e[1] - o[1]);
    }
    println!();
    println!(
        "max ego speed {maxv:.2}; start {:?} end {:?}",
        tr.ego[0],
        tr.ego[n - 1]
    );
}
