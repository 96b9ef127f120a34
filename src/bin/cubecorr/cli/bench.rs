//! `cubecorr bench`: matches and evaluates the pairs of the shared data sets, for the cube map and for the
//! equirectangular grid, and writes a table of error and time per pair and per category (CSV and Markdown).
//!
//! Sumner: all ordered pairs of poses 01-09 per animal (72 per animal; identity ground truth). TOSCA-5k:
//! `test_pairs.txt` (ground truth from `corres/NAME.vts`); pairs with a mesh that is not a closed genus-zero
//! manifold (victoria10) are reported as skipped with the reason.
//!
//! Pairs run grouped by target: the target's heat-method distance fields at its ground-truth vertices are
//! computed once into a [`DistanceTable`] and serve every source and grid matched onto it (the tables list the
//! pairs in their usual order).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use cubecorr::eval::{inconsistent_rows, DistanceTable, GroundTruth, HeatGeodesics, HeatOptions, TRUTH_INCONSISTENCY};
use cubecorr::evaluate::evaluate_forward_with;
use cubecorr::pipeline::{match_prepared_with, prepare, FlowEngine, Grid, MapAgreement, MatchOptions, PreparedShape, ReregistrationReport, ThoroughReport};
use cubecorr::{Progress, Result, TriMesh};

use super::common::{load, Stopwatch};
use super::eval_cmd::border_flags;
use super::match_cmd::{print_flow_notices, FlowArg};

/// Arguments of `bench`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Data directory (with sumner/ and tosca5k/).
    #[arg(long, default_value = "../shared/data")]
    data: PathBuf,
    /// Which sets: sumner, tosca or all.
    #[arg(long, default_value = "all")]
    set: String,
    /// At most this many pairs per category (0 = all).
    #[arg(long, default_value_t = 0)]
    limit: usize,
    /// Grids: cube, equirect or both.
    #[arg(long, default_value = "both")]
    grid: String,
    /// Only pairs whose names (`SOURCE:TARGET`) contain this, or one of several separated by commas (e.g.
    /// `cat-01` or `cat-05:cat-07,lion-04:lion-01`).
    #[arg(long)]
    filter: Option<String>,
    /// Output directory for results.csv and results.md.
    #[arg(short, long, default_value = "out/bench")]
    output: PathBuf,
    /// Further match options as JSON.
    #[arg(long)]
    options: Option<String>,
    /// Where the optical flow runs (as `cubecorr match --flow`); one GPU context serves every pair.
    /// Overrides `flow` in `--options`; default `auto`.
    #[arg(long, value_enum)]
    flow: Option<FlowArg>,
}

struct Pair {
    category: String,
    source: PathBuf,
    target: PathBuf,
    truth: GroundTruthSpec,
}

enum GroundTruthSpec {
    Identity,
    Vts(PathBuf, PathBuf),
}

fn name_of(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

fn pairs(args: &Args) -> Result<Vec<Pair>> {
    let bad = |name: &'static str, message: String| cubecorr::Error::InvalidOption { name, message };
    if !["all", "sumner", "tosca"].contains(&args.set.as_str()) {
        return Err(bad("set", format!("expected sumner, tosca or all, got {:?}", args.set)));
    }
    let mut out = Vec::new();
    let want = |s: &str| args.set == "all" || args.set == s;
    // a set named alone must be there; under `all`, at least one of them
    let sets = [("sumner", args.data.join("sumner")), ("tosca", args.data.join("tosca5k").join("test_pairs.txt"))];
    let missing: Vec<String> = sets.iter().filter(|(s, path)| want(s) && !path.exists()).map(|(_, path)| path.display().to_string()).collect();
    if missing.len() == sets.iter().filter(|(s, _)| want(s)).count() {
        return Err(cubecorr::Error::Io(format!(
            "bench: no data: {} not found (--data names the directory with sumner/ and tosca5k/, default ../shared/data from the working directory)",
            missing.join(" and ")
        )));
    }
    if want("sumner") {
        for animal in ["cat", "lion"] {
            let mut n = 0;
            for a in 1..=9 {
                for b in 1..=9 {
                    if a == b {
                        continue;
                    }
                    let dir = args.data.join("sumner");
                    let p = Pair {
                        category: format!("sumner-{animal}"),
                        source: dir.join(format!("{animal}-{a:02}.obj")),
                        target: dir.join(format!("{animal}-{b:02}.obj")),
                        truth: GroundTruthSpec::Identity,
                    };
                    if keep(args, &p) && (args.limit == 0 || n < args.limit) && p.source.exists() {
                        out.push(p);
                        n += 1;
                    }
                }
            }
        }
    }
    if want("tosca") {
        let dir = args.data.join("tosca5k");
        let list = std::fs::read_to_string(dir.join("test_pairs.txt")).unwrap_or_default();
        let mut per_class: BTreeMap<String, usize> = BTreeMap::new();
        for line in list.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() != 2 {
                continue;
            }
            let class: String = f[0].trim_end_matches(|c: char| c.is_ascii_digit()).to_string();
            let p = Pair {
                category: format!("tosca-{class}"),
                source: dir.join(format!("{}.off", f[0])),
                target: dir.join(format!("{}.off", f[1])),
                truth: GroundTruthSpec::Vts(dir.join("corres").join(format!("{}.vts", f[0])), dir.join("corres").join(format!("{}.vts", f[1]))),
            };
            let n = per_class.entry(class).or_insert(0);
            if keep(args, &p) && (args.limit == 0 || *n < args.limit) {
                out.push(p);
                *n += 1;
            }
        }
    }
    Ok(out)
}

fn keep(args: &Args, p: &Pair) -> bool {
    match &args.filter {
        Some(f) => {
            let name = format!("{}:{}", name_of(&p.source), name_of(&p.target));
            f.split(',').any(|part| !part.is_empty() && name.contains(part))
        }
        None => true,
    }
}

#[derive(Default, Clone)]
struct Row {
    category: String,
    source: String,
    target: String,
    grid: &'static str,
    status: String,
    mean: f64,
    median: f64,
    p95: f64,
    p99: f64,
    border_mean: f64,
    border_count: usize,
    cqc_05: f64,
    /// Match time: both shapes' preparation (sphere map, HKS) plus alignment and registration.
    seconds: f64,
    /// Number of rotation candidates registered.
    candidates: usize,
    /// Evaluation time (building the target's distance table, when this pair is the first onto it).
    eval_seconds: f64,
    /// Ground-truth correspondences that jump away from their neighbours' (`eval::inconsistent_rows`; 0
    /// for the identity).
    inconsistent: usize,
    /// Mean and p99 NGE without those correspondences.
    consistent_mean: f64,
    consistent_p99: f64,
    /// Turn of the rotation polish, degrees (`MatchReport::polish`; `None` when the polish is off).
    polish_degrees: Option<f64>,
    /// Each re-registration round looked at (`MatchReport::reregistration`; empty when the gate is off).
    reregistration: Vec<ReregistrationReport>,
    /// The returned maps' agreement (`MatchReport::agreement`).
    agreement: Option<MapAgreement>,
    /// The thorough refinement (`MatchReport::thorough`; `None` when off or over its gate).
    thorough: Option<ThoroughReport>,
}

/// What a re-registration round did: `under_gate` (no second registration), `refused` (re-registered, the
/// first maps kept), `kept` (the new maps kept for their shorter round trip) or `kept_agreement` (kept for
/// the signals' agreement through them, `MatchOptions::reregister_curvature_rise`, with a round trip not
/// shorter); a kept start other than the full step (`MatchOptions::reregister_steps`) is appended as
/// `@fraction`, e.g. `kept@0.5`.
fn rerun_label(r: &ReregistrationReport) -> String {
    let label = match (r.round_trips, r.kept) {
        ((_, None), _) => "under_gate",
        (_, false) => "refused",
        ((before, Some(after)), true) if after < before => "kept",
        (_, true) => "kept_agreement",
    };
    match r.trials.iter().find(|t| t.kept) {
        Some(t) if t.step != 1.0 => format!("{label}@{}", t.step),
        _ => label.to_string(),
    }
}

/// The curvature agreement through the first and the re-registered maps of a round
/// (`ReregistrationReport::agreements`), `before>after`; empty under the gate.
fn agreement_change(r: &ReregistrationReport) -> String {
    r.agreements.map(|(old, new)| format!("{:.4}>{:.4}", old.curvature, new.curvature)).unwrap_or_default()
}

pub fn run(args: Args) -> Result<i32> {
    let grids: Vec<(Grid, &'static str)> = match args.grid.as_str() {
        "cube" => vec![(Grid::Cube, "cube")],
        "equirect" => vec![(Grid::Equirect, "equirect")],
        "both" => vec![(Grid::Cube, "cube"), (Grid::Equirect, "equirect")],
        other => return Err(cubecorr::Error::InvalidOption { name: "grid", message: format!("expected cube, equirect or both, got {other:?}") }),
    };
    let mut base = cubecorr::pipeline::MatchOptions::from_json(args.options.as_deref().unwrap_or("{}"))?;
    if let Some(f) = args.flow {
        base.flow = f.into();
    }
    let list = pairs(&args)?;
    if list.is_empty() {
        let message = match &args.filter {
            Some(f) => format!("no pair of the data in {} matches {f:?}", args.data.display()),
            None => format!("no pair found in {} (set {})", args.data.display(), args.set),
        };
        return Err(cubecorr::Error::InvalidOption { name: "filter", message });
    }
    let mut engine = FlowEngine::new_blocking(base.flow)?;
    print_flow_notices(engine.notices());
    eprintln!("bench: flow on {}{}", engine.device(), engine.adapter_name().map(|a| format!(" (adapter {a})")).unwrap_or_default());
    eprintln!("bench: {} pairs x {} grids", list.len(), grids.len());
    let mut prepared: BTreeMap<PathBuf, std::result::Result<PreparedShape, String>> = BTreeMap::new();
    let mut table: Option<(PathBuf, DistanceTable)> = None;
    // Run order: grouped by target (stable), so one distance table serves every pair onto it.
    let mut order: Vec<usize> = (0..list.len()).collect();
    order.sort_by(|&a, &b| list[a].target.cmp(&list[b].target));
    let mut rows: Vec<(usize, Row)> = Vec::new();
    std::fs::create_dir_all(&args.output)?;
    for (done, &pi) in order.iter().enumerate() {
        let pair = &list[pi];
        for p in [&pair.source, &pair.target] {
            if !prepared.contains_key(p) {
                let r = load(p).and_then(|l| prepare(&l.mesh, &base, &Progress::none())).map_err(|e| e.to_string());
                prepared.insert(p.clone(), r);
            }
        }
        for (grid, gname) in &grids {
            let mut row = Row {
                category: pair.category.clone(),
                source: name_of(&pair.source),
                target: name_of(&pair.target),
                grid: gname,
                ..Row::default()
            };
            let notices_before = engine.notices().len();
            let outcome = run_pair(pair, *grid, &base, &mut engine, &prepared, &mut table);
            print_flow_notices(&engine.notices()[notices_before..]);
            match outcome {
                Ok(r) => row = Row { category: row.category, source: row.source, target: row.target, grid: gname, ..r },
                Err(e) => row.status = format!("skipped: {e}"),
            }
            eprintln!(
                "[{}/{}] {} {} -> {} ({}): {}",
                done + 1,
                list.len(),
                row.category,
                row.source,
                row.target,
                gname,
                if row.status.is_empty() {
                    format!(
                        "mean {:.4} p95 {:.4} border {:.4} in {:.2} s (+ {:.2} s evaluation){}",
                        row.mean,
                        row.p95,
                        row.border_mean,
                        row.seconds,
                        row.eval_seconds,
                        row.reregistration.iter().map(|r| format!(", re-registration at {:.1} deg: {}", r.degrees, rerun_label(r))).collect::<String>()
                    )
                } else {
                    row.status.clone()
                }
            );
            rows.push((pi, row));
        }
        rows.sort_by_key(|(i, _)| *i);
        let sorted: Vec<Row> = rows.iter().map(|(_, r)| r.clone()).collect();
        write_tables(&args.output, &sorted)?;
    }
    let rows: Vec<Row> = rows.into_iter().map(|(_, r)| r).collect();
    write_tables(&args.output, &rows)?;
    println!("{}", std::fs::read_to_string(args.output.join("results.md"))?);
    Ok(0)
}

fn run_pair(
    pair: &Pair,
    grid: Grid,
    base: &MatchOptions,
    engine: &mut FlowEngine,
    prepared: &BTreeMap<PathBuf, std::result::Result<PreparedShape, String>>,
    table: &mut Option<(PathBuf, DistanceTable)>,
) -> std::result::Result<Row, String> {
    let src = prepared[&pair.source].as_ref().map_err(|e| format!("{}: {e}", pair.source.display()))?;
    let tgt = prepared[&pair.target].as_ref().map_err(|e| format!("{}: {e}", pair.target.display()))?;
    let opts = MatchOptions { grid, ..base.clone() };
    let mut clock = Stopwatch::start();
    let result = match_prepared_with(src, tgt, &opts, engine, &Progress::none()).map_err(|e| e.to_string())?;
    let seconds = clock.lap() + src.seconds.0 + src.seconds.1 + tgt.seconds.0 + tgt.seconds.1;
    let truth = match &pair.truth {
        GroundTruthSpec::Identity => GroundTruth::Identity,
        GroundTruthSpec::Vts(a, b) => {
            let rd = |p: &PathBuf| std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()));
            GroundTruth::from_vts(&rd(a)?, &rd(b)?).map_err(|e| e.to_string())?
        }
    };
    let target_mesh: &TriMesh = &tgt.mesh;
    let (_, needed) = truth.resolve(result.forward.len(), target_mesh.vertex_count()).map_err(|e| e.to_string())?;
    let reusable = matches!(table, Some((p, t)) if *p == pair.target && t.covers(&needed));
    if !reusable {
        *table = None; // free the previous target's table before building the next
        let heat = HeatGeodesics::new(target_mesh, &HeatOptions::default()).map_err(|e| e.to_string())?;
        let t = DistanceTable::new(&heat, &needed, &Progress::none()).map_err(|e| e.to_string())?;
        *table = Some((pair.target.clone(), t));
    }
    let Some((_, geo)) = table.as_ref() else { return Err("no distance table".into()) };
    let border = border_flags(&result.target_sphere_initial, &truth, result.forward.len()).map_err(|e| e.to_string())?;
    let mut e = evaluate_forward_with(target_mesh, geo, &result.forward, &border, &truth, &Progress::none()).map_err(|e| e.to_string())?;
    let flags = inconsistent_rows(&src.mesh, target_mesh, geo, &truth, TRUTH_INCONSISTENCY, &Progress::none()).map_err(|e| e.to_string())?;
    e.set_inconsistent_rows(&flags).map_err(|e| e.to_string())?;
    let consistent = e.consistent.unwrap_or(e.all);
    Ok(Row {
        status: String::new(),
        mean: e.all.mean,
        median: e.all.median,
        p95: e.all.p95,
        p99: e.all.p99,
        border_mean: e.border.mean,
        border_count: e.border.count,
        cqc_05: e.all.cqc_05,
        seconds,
        candidates: result.report.candidates.len(),
        eval_seconds: clock.lap(),
        inconsistent: e.inconsistent_rows,
        consistent_mean: consistent.mean,
        consistent_p99: consistent.p99,
        polish_degrees: result.report.polish.as_ref().map(|p| p.degrees),
        reregistration: result.report.reregistration.clone(),
        agreement: result.report.agreement,
        thorough: result.report.thorough,
        ..Row::default()
    })
}

/// Every start of a round (`ReregistrationReport::trials`) against the round's first maps:
/// `first rt=R c=C h=H|step=S rt=R c=C h=H pass|...` with the mean round trip `rt` and the curvature `c` and
/// HKS `h` agreements of each, and `pass`, `kept` or `fail` (`fail_hks` for a shorter round trip refused
/// for the HKS agreement's fall, `MatchOptions::reregister_round_trip_hks_tolerance`); empty under the gate.
/// A start fused with the first maps (`MatchOptions::reregister_fusion`; it failed on its own) has
/// ` fused=P/F` before its verdict, `P` disputed patches of which `F` were taken from the first maps, and
/// its figures are the fused maps'.
fn start_figures(r: &ReregistrationReport) -> String {
    let Some((old, _)) = r.agreements else { return String::new() };
    let mut out = format!("first rt={:.5} c={:.4} h={:.4}", r.round_trips.0, old.curvature, old.hks);
    for t in &r.trials {
        let verdict = match (t.kept, t.passes) {
            (true, _) => "kept",
            (false, true) => "pass",
            (false, false) if t.round_trip < r.round_trips.0 => "fail_hks",
            (false, false) => "fail",
        };
        let _ = write!(out, "|step={} rt={:.5} c={:.4} h={:.4} ", t.step, t.round_trip, t.agreement.curvature, t.agreement.hks);
        if let Some((patches, from_first)) = t.fused_patches {
            let _ = write!(out, "fused={patches}/{from_first} ");
        }
        out.push_str(verdict);
    }
    out
}

/// What the thorough refinement did (`MatchOptions::thorough_gate`): `kept` or `refused`, with the HKS
/// and curvature agreements before and after (TOSCA cat1 -> cat9: `kept h=0.9674>0.9790 c=0.8597>0.8765`).
fn thorough_label(t: ThoroughReport) -> String {
    let verdict = if t.kept { "kept" } else { "refused" };
    format!("{verdict} h={:.4}>{:.4} c={:.4}>{:.4}", t.before.hks, t.after.hks, t.before.curvature, t.after.curvature)
}

fn write_tables(dir: &Path, rows: &[Row]) -> Result<()> {
    let mut csv = String::from("category,source,target,grid,status,mean,median,p95,p99,border_mean,border_count,cqc_05,seconds,eval_seconds,candidates,gt_inconsistent,consistent_mean,consistent_p99,polish_degrees,reregister_degrees,reregistration,reregister_curvature,reregister_starts,curvature_agreement,hks_agreement,thorough\n");
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{},{:.4},{:.3},{:.3},{},{},{:.6},{:.6},{},{},{},{},{},{},{},{}",
            r.category,
            r.source,
            r.target,
            r.grid,
            if r.status.is_empty() { "ok" } else { &r.status },
            r.mean,
            r.median,
            r.p95,
            r.p99,
            r.border_mean,
            r.border_count,
            r.cqc_05,
            r.seconds,
            r.eval_seconds,
            r.candidates,
            r.inconsistent,
            r.consistent_mean,
            r.consistent_p99,
            r.polish_degrees.map(|d| format!("{d:.2}")).unwrap_or_default(),
            r.reregistration.iter().map(|x| format!("{:.2}", x.degrees)).collect::<Vec<_>>().join(";"),
            r.reregistration.iter().map(rerun_label).collect::<Vec<_>>().join(";"),
            r.reregistration.iter().map(agreement_change).collect::<Vec<_>>().join(";"),
            r.reregistration.iter().map(start_figures).collect::<Vec<_>>().join(";"),
            r.agreement.map(|a| format!("{:.4}", a.curvature)).unwrap_or_default(),
            r.agreement.map(|a| format!("{:.4}", a.hks)).unwrap_or_default(),
            r.thorough.map(thorough_label).unwrap_or_default()
        );
    }
    std::fs::write(dir.join("results.csv"), csv)?;
    let mut md = String::from("| category | grid | pairs | mean NGE | median | p95 | p99 (max over pairs) | border mean | CQC@0.05 | s/pair | mean > 0.2 | skipped | mean, consistent GT | p99 (max), consistent GT |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut groups: BTreeMap<(String, &str), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        groups.entry((r.category.clone(), r.grid)).or_default().push(r);
    }
    for ((cat, grid), rs) in &groups {
        let ok: Vec<&&Row> = rs.iter().filter(|r| r.status.is_empty()).collect();
        let n = ok.len().max(1) as f64;
        let avg = |f: fn(&Row) -> f64| ok.iter().map(|r| f(r)).sum::<f64>() / n;
        let p99max = ok.iter().map(|r| r.p99).fold(0.0, f64::max);
        let consistent_p99max = ok.iter().map(|r| r.consistent_p99).fold(0.0, f64::max);
        let _ = writeln!(
            md,
            "| {cat} | {grid} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {:.2} | {} | {} | {:.4} | {:.4} |",
            ok.len(),
            avg(|r| r.mean),
            avg(|r| r.median),
            avg(|r| r.p95),
            p99max,
            avg(|r| r.border_mean),
            avg(|r| r.cqc_05),
            avg(|r| r.seconds),
            ok.iter().filter(|r| r.mean > 0.2).count(),
            rs.len() - ok.len(),
            avg(|r| r.consistent_mean),
            consistent_p99max
        );
    }
    md.push_str("\n`mean > 0.2`: pairs whose mean NGE exceeds 0.2 (a wrong global match, not a local error).\n`consistent GT`: without the ground-truth correspondences that jump more than 0.1 sqrt(area) from their neighbours' (TOSCA's remeshed .vts files near touching parts; the same as all vertices for the identity).\nPer pair: see results.csv. NGE = geodesic error on the target / sqrt(target area), heat-method geodesics.\n");
    std::fs::write(dir.join("results.md"), md)?;
    Ok(())
}
