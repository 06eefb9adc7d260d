//! What each subcommand does: load and check its inputs, call the crates, report. Every error
//! is returned to `main`, which prints it on one line and picks the exit code.

mod assess;
mod config_cmd;
mod eval;
mod sim;
mod study;
mod train;
pub(crate) mod view;

use crate::cli::*;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use sylva_env::config;
use sylva_env::error::{Error, Result};

pub(crate) fn bar(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:30}] {pos}/{len} {elapsed}<{eta}")
            .unwrap()
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

pub(crate) fn run(cmd: Cmd) -> Result<()> {
    match cmd {
        Cmd::Simulate(a) => sim::simulate(a),
        Cmd::Map(a) => sim::map(a),
        Cmd::Assess(a) => assess::assess(*a),
        Cmd::Quality(a) => sim::quality(a),
        Cmd::Study { what: StudyCmd::Viewpoints { config, out } } => study::viewpoints(&config, &out),
        Cmd::Study { what: StudyCmd::Metrics { config, out } } => study::metrics(&config, &out),
        Cmd::Predictor { what: PredictorCmd::Inspect { file } } => study::inspect(&file),
        Cmd::Predictor { what: PredictorCmd::Train { config, out } } => study::predictor(&config, &out),
        Cmd::Train { config, out, resume, seed, steps } => train::train(config, &out, resume, seed, steps),
        Cmd::Config { kind, name } => config_cmd::show(&kind, name.as_deref()),
        Cmd::View { dir, out } => {
            println!("{}", view::view(&dir, out.as_deref())?.display());
            Ok(())
        }
        Cmd::Plan { map, policy, pose, steps, step, task, sims, json } => {
            let p: Vec<f32> = pose
                .split(',')
                .map(|v| v.trim().parse::<f32>())
                .collect::<std::result::Result<_, _>>()
                .ok()
                .filter(|p: &Vec<f32>| (2..=3).contains(&p.len()) && p.iter().all(|v| v.is_finite()))
                .ok_or_else(|| {
                    sylva_env::error::Error::input(format!(
                        "--pose `{pose}`: expected x,y or x,y,yaw (metres, radians)"
                    ))
                })?;
            if let Some(s) = sims {
                in_range("plan", "--sims", s, 1, sylva_eval::task::MAX_SIMS)?;
            }
            let r = sylva_eval::plan::plan(&sylva_eval::plan::PlanRequest {
                map,
                policy,
                pose: [p[0], p[1]],
                steps,
                step,
                task,
                sims,
            })?;
            if json {
                print_json(&r, true);
            } else {
                println!(
                    "next move: action {} ({:+}, {:+}) to cell {:?} (x {:.2}, y {:.2})",
                    r.action, r.delta[0], r.delta[1], r.next_cell, r.next_position[0], r.next_position[1]
                );
                println!(
                    "goal {} move(s) ahead: cell {:?} (x {:.2}, y {:.2}), heatmap {:.3} (here {:.3}){}",
                    r.path.len() - 1,
                    r.goal_cell,
                    r.goal_position[0],
                    r.goal_position[1],
                    r.heat_at_goal,
                    r.heat_here,
                    r.planner_goal.map(|g| format!("; the planner's goal: cell {g:?}")).unwrap_or_default()
                );
                println!(
                    "decision: {:.2} ms ({}, step {}, {} earlier observation(s))",
                    r.decision_ms, r.policy, r.step, r.history
                );
            }
            Ok(())
        }
        Cmd::Export { run, step, out, onnx } => {
            let dir = match (run, out, onnx) {
                (_, _, Some(dir)) => {
                    sylva_agent::exported::add_onnx(&dir)?;
                    dir
                }
                (Some(run), Some(out), None) => sylva_train::export::export(&run, step, &out)?,
                _ => unreachable!("clap: a run and --out, or --onnx"),
            };
            println!("{}", dir.display());
            Ok(())
        }
        Cmd::Eval(a) => eval::eval(*a),
        Cmd::Demo { out, goals } => {
            let goals = in_range("demo", "--goals", goals, 1, 1000)?;
            let pb = bar(goals + 1, "demo");
            let path = crate::demo::run(&out, goals, on_bar(&pb), |dir| {
                pb.set_message("policies");
                let progress = |k: usize, n: usize| {
                    pb.set_length(n as u64);
                    pb.set_position(k as u64);
                };
                let nbv = sylva_eval::nbv::demo_section(&dir.join("nbv"), progress)?;
                pb.set_message("learned");
                // The shipped policies: from the working folder, else from the source tree.
                let mut shipped = PathBuf::from("policies");
                if !shipped.is_dir() {
                    shipped = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/policies"));
                }
                let learned =
                    sylva_eval::task::demo_section(&dir.join("tasks"), &shipped, &[101, 102], progress)?;
                // A 3D view of each task's recorded episodes, beside their GIFs.
                let mut views = vec![];
                for task in ["quality-3d", "quality-2d", "coverage-3d", "coverage-2d"] {
                    if dir.join("tasks").join(task).join("record").is_dir() {
                        view::view(&dir.join("tasks").join(task), None)?;
                        views.push(format!("[`tasks/{task}/view.html`](tasks/{task}/view.html)"));
                    }
                }
                let views = if views.is_empty() {
                    String::new()
                } else {
                    format!(
                        "The recorded episodes' final maps in 3D (open in a browser): {}.\n",
                        views.join(", ")
                    )
                };
                Ok(format!("{nbv}\n{learned}{views}"))
            })?;
            pb.finish_and_clear();
            println!("{}", path.join("demo.md").display());
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Assess { json, scans, poses } } => {
            print_json(&assess::bench(&scans, &poses)?, json);
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Sim { json, world, scans_3d, scans_2d } } => {
            print_json(
                &crate::bench::bench_sim(
                    &world,
                    in_range("bench sim", "--scans-3d", scans_3d, 1, 100_000)?,
                    in_range("bench sim", "--scans-2d", scans_2d, 1, 1_000_000)?,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Predictor { json, predictor, scans } } => {
            print_json(
                &crate::bench::bench_predictor(
                    &predictor,
                    in_range("bench predictor", "--scans", scans, 1, 100_000)?,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Nbv { json, world, repeats, policy } } => {
            let kinds = sylva_env::goal::PolicyKind::parse_list(&policy)?;
            print_json(
                &crate::bench::bench_nbv(
                    &world,
                    in_range("bench nbv", "--repeats", repeats, 1, 1000)?,
                    &kinds,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Env { json, task, dim, envs, steps, seed } } => {
            let name = task_name(&task, &dim)?;
            print_json(
                &crate::bench::bench_env(
                    &name,
                    in_range("bench env", "--envs", envs, 1, 256)?,
                    in_range("bench env", "--steps", steps, 1, 100_000_000)?,
                    seed,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Selfplay { json, config, steps, warmup } } => {
            let (cfg, label) = sylva_train::load_config(&config)?;
            print_json(
                &sylva_train::bench::bench_selfplay(
                    &cfg,
                    &label,
                    in_range("bench selfplay", "--steps", steps, 1, 1_000_000)?,
                    in_range("bench selfplay", "--warmup", warmup, 0, 1_000_000)?,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Learner { json, config, steps, warmup } } => {
            let (cfg, label) = sylva_train::load_config(&config)?;
            print_json(
                &sylva_train::bench::bench_learner(
                    &cfg,
                    &label,
                    in_range("bench learner", "--steps", steps, 1, 1_000_000)?,
                    in_range("bench learner", "--warmup", warmup, 0, 1_000_000)?,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench {
            what: BenchCmd::Runtime { json, policy, task, episodes, seed, sims, max_steps, dump, dump_rows },
        } => {
            let episodes = in_range("bench runtime", "--episodes", episodes, 1, 100_000)?;
            if let Some(s) = sims {
                in_range("bench runtime", "--sims", s, 1, sylva_eval::task::MAX_SIMS)?;
            }
            if let Some(m) = max_steps {
                in_range("bench runtime", "--max-steps", m, 1, 1_000_000)?;
            }
            let rows = in_range("bench runtime", "--dump-rows", dump_rows, 1, 1_000_000)?;
            let seeds = (0..episodes as u64).map(|k| seed.wrapping_add(k)).collect();
            print_json(
                &sylva_eval::task::bench_runtime(
                    &policy,
                    task.as_deref(),
                    seeds,
                    sims,
                    max_steps,
                    dump.as_deref().map(|d| (d, rows)),
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Mcts { json, batch, sims, actions, net, gumbel, seed } } => {
            print_json(&sylva_agent::bench::bench_mcts(batch, sims, actions, &net, gumbel, seed)?, json);
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Metrics { json, cuboids } } => {
            print_json(
                &sylva_env::quality::bench_metrics(in_range(
                    "bench metrics",
                    "--cuboids",
                    cuboids,
                    1,
                    100_000,
                )?)?,
                json,
            );
            Ok(())
        }
    }
}

/// A one-line error naming the first of `flags` that is set, which does not apply `with`.
fn refuse_flags(flags: &[(&str, bool)], with: &str) -> Result<()> {
    match flags.iter().find(|(_, set)| *set) {
        Some((flag, _)) => Err(Error::input(format!("{flag} does not apply with {with}"))),
        None => Ok(()),
    }
}

/// A progress callback `(stage, done, total)` drawing on `pb`.
fn on_bar(pb: &ProgressBar) -> impl FnMut(&str, usize, usize) + Send + '_ {
    move |stage, k, n| {
        pb.set_message(stage.to_string());
        pb.set_length(n as u64);
        pb.set_position(k as u64);
    }
}

/// One line with `--json`, pretty otherwise.
fn print_json<T: serde::Serialize>(v: &T, one_line: bool) {
    let text = if one_line { serde_json::to_string(v) } else { serde_json::to_string_pretty(v) };
    println!("{}", text.expect("serializable"));
}

/// A task preset from `--task KIND --dim 2d|3d`, or `--task` a preset name / file as is.
fn task_name(task: &str, dim: &str) -> sylva_env::Result<String> {
    if task == "coverage" || task == "quality" {
        match dim {
            "2d" | "3d" => Ok(format!("{task}-{dim}")),
            _ => Err(sylva_env::Error::input(format!("--dim {dim}: allowed 2d, 3d"))),
        }
    } else {
        Ok(task.to_string())
    }
}

/// A count flag checked against its stated range (one-line error, exit 2, outside it).
pub(super) fn in_range(cmd: &str, flag: &str, v: usize, lo: usize, hi: usize) -> Result<usize> {
    sylva_env::error::check_range(&format!("sylva {cmd}"), flag, v, lo, hi).map(|_| v)
}
