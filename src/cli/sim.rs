//! `reckon sim`: run a simulated mission in-process and print the paper's
//! Table 1 (dead-reckoning error before and after calibration, k and β true
//! versus identified). A thin shell over [`crate::sim`].

use crate::sim::{self, Scenario};
use anyhow::Context;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Built-in scenario name (lake, lake-5km, lake-2800m, lawnmower, ahrs, lake-ideal, straight, lake-bursts, sitl-dive; see --list) or a scenario TOML file.
    #[arg(long, default_value = sim::scenario::DEFAULT_SCENARIO)]
    pub scenario: String,
    /// Random seed (default: the scenario's `seed`). With --monte-carlo, the first seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write the result as JSON to FILE (`-` for stdout; the table then goes to stderr).
    #[arg(long, value_name = "FILE")]
    pub json: Option<String>,
    /// Write SVG plots like the paper's Fig. 4–7 into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Run N seeds and print CEP50 / R95 of the terminal error and the calibration's efficiency.
    #[arg(long, value_name = "N")]
    pub monte_carlo: Option<usize>,
    /// With --monte-carlo: compare the lost-bottom-lock policies instead (hold; coast with the
    /// bridge published at once; coast with it blended over `bridge_blend_s`) on the same seeds.
    #[arg(long, requires = "monte_carlo")]
    pub lost_lock: bool,
    /// With --monte-carlo: read reckon's body-frame outputs (VISION_POSITION_DELTA, PX4 ODOMETRY)
    /// as ArduPilot and PX4 do, before and after issue 23.4 (docs/link.md "Body-frame outputs").
    #[arg(long, requires = "monte_carlo", conflicts_with = "lost_lock")]
    pub body_frame: bool,
    /// With --monte-carlo: how many seeds run at once (default: one per core). The
    /// results are the same, bit for bit, whatever the number.
    #[arg(long, value_name = "N", requires = "monte_carlo", value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,
    /// List the built-in scenarios and exit.
    #[arg(long)]
    pub list: bool,
    /// Print the scenario's TOML (a starting point for your own) and exit.
    #[arg(long)]
    pub print_scenario: bool,
    /// Run in real time: the sensors on pseudo-terminals (paths printed) for
    /// `reckon run`, the vehicle and its autopilot on --mavlink (or the truth
    /// from an ArduPilot SITL with --truth-from). See docs/sitl.md.
    #[arg(long)]
    pub live: bool,
    /// With --live: where the simulated autopilot listens (`udpin:HOST:PORT` or `tcpin:HOST:PORT`).
    #[arg(long, value_name = "URL", default_value = "udpin:127.0.0.1:14551")]
    pub mavlink: String,
    /// With --live: take the truth from an ArduPilot SITL's SIM_STATE (`tcpout:HOST:PORT`) instead of flying the scenario.
    /// Retries a refused connection with back-off (0.5 s doubling to 8 s).
    #[arg(long, value_name = "URL", requires = "live")]
    pub truth_from: Option<String>,
    /// With --truth-from: set the experiment's ArduSub parameters (docs/sitl.md) with PARAM_SET,
    /// each checked by the PARAM_VALUE read back, before anything else.
    #[arg(long, requires = "truth_from")]
    pub set_params: bool,
    /// With --truth-from: fly the scenario's mission on the SITL (ALT_HOLD, armed, MANUAL_CONTROL),
    /// then stop. Implies --set-params.
    #[arg(long, requires = "truth_from")]
    pub fly: bool,
    /// With --set-params (or --fly): the SITL's simulated GPS1: `3d` (NMEA, a plain 3D fix) or `rtk`
    /// (u-blox, ArduPilot SITL's default, which reports an RTK fix).
    #[arg(long, value_name = "KIND", default_value = "3d", value_parser = ["3d", "rtk"])]
    pub gps1: String,
    /// Write the experiment's ArduSub parameters as a .parm file (for `ardusub --defaults
    /// sub.parm,FILE`) and exit.
    #[arg(long, value_name = "FILE", conflicts_with = "live")]
    pub write_parm: Option<PathBuf>,
    /// With --live: stop after this many seconds (default: the mission's end, or Ctrl-C / SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    /// With --live: write a `reckon run` configuration for these ports to FILE.
    #[arg(long, value_name = "FILE")]
    pub write_config: Option<PathBuf>,
    /// With --live: record the truth (the fixture's truth.csv columns) to FILE.
    #[arg(long, value_name = "FILE")]
    pub truth_csv: Option<PathBuf>,
    /// With --truth-from: switch the SITL's GPS off (`SIM_GPS1_ENABLE = 0`) below this depth (m).
    #[arg(long, value_name = "M", default_value_t = 4.0)]
    pub gps_off_depth_m: f64,
    /// With --truth-from: switch it on again above this depth (m), and at exit.
    #[arg(long, value_name = "M", default_value_t = 1.0)]
    pub gps_on_depth_m: f64,
    /// With --truth-from: the SITL altitude of the water surface (m); depth = this − SIM_STATE alt.
    #[arg(
        long,
        value_name = "M",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub surface_alt_m: f64,
    /// With --truth-from: the URL `reckon run` uses to reach the SITL, for --write-config.
    #[arg(long, value_name = "URL", default_value = "tcpout:127.0.0.1:5762")]
    pub reckon_mavlink: String,
    /// With --live: seconds between status log lines.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    pub status_every_s: f64,
}

fn emit_json(target: &str, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    if target == "-" {
        std::io::stdout().write_all(text.as_bytes())?;
    } else {
        std::fs::write(target, text).with_context(|| format!("writing {target}"))?;
    }
    Ok(())
}

/// `--list`: the built-in scenarios, one line each.
fn list_scenarios() -> anyhow::Result<()> {
    for (name, text) in sim::scenario::BUILT_IN {
        let s = Scenario::from_toml(text, name)?;
        println!("{name:12} {}", s.description);
    }
    Ok(())
}

/// `--print-scenario`: a built-in's TOML, or the file's.
fn print_scenario(name: &str) -> anyhow::Result<()> {
    match sim::scenario::BUILT_IN.iter().find(|(n, _)| *n == name) {
        Some((_, text)) => print!("{text}"),
        None => print!("{}", std::fs::read_to_string(name)?),
    }
    Ok(())
}

/// `--monte-carlo N --lost-lock`: the lost-lock variants on the same seeds.
fn lost_lock(
    scenario: &Scenario,
    seed: u64,
    n: usize,
    json: Option<&str>,
    print_table: impl Fn(String),
) -> anyhow::Result<()> {
    let blend_s = if scenario.nav.bridge_blend_s > 0.0 {
        scenario.nav.bridge_blend_s
    } else {
        crate::nav::NavConfig::default().bridge_blend_s
    };
    let variants = sim::lost_lock::Variant::standard(blend_s);
    tracing::info!(scenario = %scenario.name, first_seed = seed, runs = n, "lost-lock comparison");
    let stats = sim::lost_lock::compare_variants(scenario, seed, n, &variants)?;
    let table = sim::lost_lock::table(&stats);
    comparison_out(
        "--lost-lock",
        (scenario, seed, n),
        &table,
        &stats,
        json,
        print_table,
    )
}

/// A comparison's table, headed by what was compared on which seeds, and
/// its JSON when asked.
fn comparison_out(
    flag: &str,
    (scenario, seed, n): (&Scenario, u64, usize),
    table: &str,
    stats: &impl serde::Serialize,
    json: Option<&str>,
    print_table: impl Fn(String),
) -> anyhow::Result<()> {
    print_table(format!(
        "reckon sim --monte-carlo {flag} — scenario `{}`, seeds {}–{}\n{table}",
        scenario.name,
        seed,
        seed + n as u64 - 1,
    ));
    if let Some(target) = json {
        emit_json(target, &serde_json::to_value(stats)?)?;
    }
    Ok(())
}

/// `--monte-carlo N` (or `--lost-lock`) on the current rayon pool, with a
/// progress bar when stderr is a terminal.
fn monte_carlo(
    scenario: &Scenario,
    seed: u64,
    n: usize,
    args: &Args,
    print_table: impl Fn(String),
) -> anyhow::Result<()> {
    if args.lost_lock {
        return lost_lock(scenario, seed, n, args.json.as_deref(), print_table);
    }
    if args.body_frame {
        let stats = sim::body_frame::compare(scenario, seed, n)?;
        let table = sim::body_frame::table(&stats);
        let json = args.json.as_deref();
        return comparison_out(
            "--body-frame",
            (scenario, seed, n),
            &table,
            &stats,
            json,
            print_table,
        );
    }
    tracing::info!(scenario = %scenario.name, first_seed = seed, runs = n, "monte carlo");
    let bar = progress_bar(n);
    let (mc, reports) = sim::monte_carlo(scenario, seed, n, |i| {
        bar.set_position(i as u64);
        if bar.is_hidden() && i % (n / 10).max(1) == 0 {
            tracing::info!(done = i, of = n, "monte carlo progress");
        }
    })?;
    bar.finish_and_clear();
    print_table(mc.table());
    if let Some(target) = &args.json {
        let mut v = serde_json::to_value(&mc)?;
        v["reports"] = serde_json::to_value(&reports)?;
        emit_json(target, &v)?;
    }
    Ok(())
}

/// A bar of `n` runs on a terminal's stderr, hidden otherwise.
fn progress_bar(n: usize) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {per_sec}, eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

pub fn main(args: Args) -> anyhow::Result<ExitCode> {
    if args.list {
        list_scenarios()?;
        return Ok(ExitCode::SUCCESS);
    }
    let scenario = Scenario::load(&args.scenario)?;
    if args.print_scenario {
        print_scenario(&args.scenario)?;
        return Ok(ExitCode::SUCCESS);
    }
    let seed = args.seed.unwrap_or(scenario.seed);
    let gps1 = crate::cli::sim_live::Gps1::from_flag(&args.gps1)?;
    if let Some(p) = &args.write_parm {
        std::fs::write(p, crate::cli::sim_live::parm_file(gps1))
            .with_context(|| format!("writing {}", p.display()))?;
        println!("parm: {}", p.display());
        return Ok(ExitCode::SUCCESS);
    }
    if args.live {
        crate::cli::sim_live::main(
            scenario,
            seed,
            crate::cli::sim_live::LiveOptions {
                mavlink: args.mavlink,
                truth_from: args.truth_from,
                duration_s: args.duration_s,
                write_config: args.write_config,
                truth_csv: args.truth_csv,
                gps_off_depth_m: args.gps_off_depth_m,
                gps_on_depth_m: args.gps_on_depth_m,
                surface_alt_m: args.surface_alt_m,
                status_every_s: args.status_every_s,
                reckon_mavlink: args.reckon_mavlink,
                set_params: args.set_params || args.fly,
                fly: args.fly,
                gps1,
            },
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    let json_to_stdout = args.json.as_deref() == Some("-");
    let print_table = |t: String| {
        if json_to_stdout {
            eprint!("{t}");
        } else {
            print!("{t}");
        }
    };
    if let Some(n) = args.monte_carlo {
        anyhow::ensure!(n >= 2, "--monte-carlo needs at least 2 runs");
        let mut pool = rayon::ThreadPoolBuilder::new();
        if let Some(j) = args.jobs {
            pool = pool.num_threads(usize::from(j));
        }
        let pool = pool
            .build()
            .context("--jobs: starting the worker threads")?;
        tracing::info!(jobs = pool.current_num_threads(), "monte carlo workers");
        pool.install(|| monte_carlo(&scenario, seed, n, &args, print_table))?;
        return Ok(ExitCode::SUCCESS);
    }
    tracing::info!(scenario = %scenario.name, seed, "simulating");
    let result = sim::run(&scenario, seed)?;
    let report = result.report()?;
    print_table(report.table());
    if let Some(dir) = &args.plot {
        let files = sim::plot::write_plots(&result, dir)?;
        for f in files {
            tracing::info!(file = %f.display(), "plot written");
        }
    }
    if let Some(target) = &args.json {
        emit_json(target, &serde_json::to_value(&report)?)?;
    }
    Ok(ExitCode::SUCCESS)
}
