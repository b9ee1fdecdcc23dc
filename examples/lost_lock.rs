//! Compare the lost-bottom-lock policies by Monte Carlo (docs/sim.md):
//! `cargo run --release --example lost_lock -- [SCENARIO] [RUNS] [FIRST_SEED]`
//! (defaults: lake-bursts, 100, 1). Prints one Markdown row per policy.

use reckon::nav::LostLockPolicy;
use reckon::sim::{lost_lock, Scenario};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map(String::as_str).unwrap_or("lake-bursts");
    let runs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let scenario = match Scenario::load(name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let policies = [LostLockPolicy::Hold, LostLockPolicy::Coast];
    let stats = match lost_lock::compare(&scenario, seed, runs, &policies) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    println!("| scenario (runs) | policy | largest along-dive error: median / worst | terminal CEP50 | σ coverage (≤ 2.45σ; ≤ 1.18σ) |");
    println!("|---|---|---|---|---|");
    for s in stats {
        println!(
            "| {name} ({}) | {:?} | {:.2} m / {:.2} m | {:.3} % | {:.1} %; {:.1} % |",
            s.runs,
            s.policy,
            s.max_error_median_m,
            s.max_error_worst_m,
            s.terminal_cep50_percent,
            100.0 * s.sigma_coverage_95,
            100.0 * s.sigma_coverage_50
        );
    }
}
