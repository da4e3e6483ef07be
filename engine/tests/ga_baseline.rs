//! The GA baseline driven through the public API the optimizer uses: an SLHD initial
//! population, user-unit evaluation through `Space`, ask/tell with batches, and a checkpoint.

use krigopt::design::{initial_design, trend_rank, Design};
use krigopt::space::Space;
use krigopt::strategy::ga::{Ga, GaSettings};
use krigopt::strategy::ProposalContext;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn branin(x: &[f64]) -> f64 {
    let (a, b, c) = (
        1.0,
        5.1 / (4.0 * std::f64::consts::PI.powi(2)),
        5.0 / std::f64::consts::PI,
    );
    let (r, s, t) = (6.0, 10.0, 1.0 / (8.0 * std::f64::consts::PI));
    a * (x[1] - b * x[0] * x[0] + c * x[0] - r).powi(2) + s * (1.0 - t) * x[0].cos() + s
}

#[test]
fn ga_from_an_slhd_on_branin_uses_exactly_150_evaluations() {
    let space = Space::from_bounds(&[(-5.0, 10.0), (0.0, 15.0)]).expect("valid bounds");
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let start = initial_design(Design::Slhd, 10, 2, 5, &mut rng).expect("10 points in 2-D");
    assert_eq!(trend_rank(&start), 3);
    let mut ga = Ga::with_initial_population(GaSettings::default(), 2, start.clone())
        .expect("valid initial population");

    let mut evaluations = 0usize;
    let mut first = Vec::new();
    let mut checkpointed = None;
    while !ga.is_done() {
        let ctx = ProposalContext {
            dim: 2,
            evaluated: &[],
            pending: &[],
            next_trial: evaluations as u64,
            remaining: Some(150 - evaluations),
            budget: Some(150),
            space: None,
            constraints: &[],
        };
        let batch = ga.propose(&ctx, 4, &mut rng);
        assert!(!batch.is_empty(), "the GA stalled with everything told");
        for (i, u) in batch.iter().enumerate() {
            let x = space.from_unit(u);
            space.check(&x).expect("GA points stay in the box");
            ga.observe(ctx.next_trial + i as u64, Some(branin(&x)));
        }
        if first.is_empty() {
            first = batch.clone();
        }
        evaluations += batch.len();
        if evaluations == 80 {
            checkpointed = Some(serde_json::to_string(&ga).expect("GA state serialises"));
        }
    }
    assert_eq!(evaluations, 150);
    assert_eq!(first[..], start[..4]);
    let (_, best) = ga.best().expect("something was told");
    // Branin's minimum is 0.398; a 150-evaluation GA gets into its neighbourhood.
    assert!(best < 2.0, "best {best}");
    let restored: Ga = serde_json::from_str(&checkpointed.expect("checkpoint taken"))
        .expect("GA state deserialises");
    assert!(restored.generation() < ga.generation());
}
