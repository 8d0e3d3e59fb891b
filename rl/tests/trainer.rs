//! The off-policy loop's evaluation protocol.

use rl::trainer::eval_seed;

#[test]
fn evaluation_episodes_of_different_training_seeds_do_not_overlap() {
    // episode i of training seed s is evaluated from env seed eval_seed(s) + i
    let episodes = 100u64;
    let ranges: Vec<(u64, u64)> = (0..50u64)
        .map(|s| (eval_seed(s), eval_seed(s).wrapping_add(episodes)))
        .collect();
    for (i, a) in ranges.iter().enumerate() {
        for b in &ranges[i + 1..] {
            assert!(
                a.1 <= b.0 || b.1 <= a.0,
                "evaluation seed ranges {a:?} and {b:?} overlap"
            );
        }
    }
    assert_eq!(eval_seed(7), eval_seed(7), "deterministic");
}
